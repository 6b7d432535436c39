//! dualexpo._native: thin bindings of dualexpo-core. Each module checks types, releases the GIL,
//! calls the core and maps its errors to dualexpo.errors; the public API is the Python package
//! around this module.

mod control;
mod correlation;
mod errors;
mod formation;
mod image;
mod metrics;
mod pool;
mod raycast;
mod sgm;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The paper's constants, from the one place the core keeps them.
    let paper = pyo3::types::PyDict::new(m.py());
    paper.set_item("alpha", dualexpo_core::paper::ALPHA)?;
    paper.set_item("tau_h", dualexpo_core::paper::TAU_H)?;
    paper.set_item("gap_ev", dualexpo_core::paper::GAP_EV)?;
    paper.set_item("low_threshold", dualexpo_core::paper::LOW_THRESHOLD)?;
    paper.set_item("high_threshold", dualexpo_core::paper::HIGH_THRESHOLD)?;
    paper.set_item("ev_min", dualexpo_core::paper::EV_MIN)?;
    paper.set_item("ev_max", dualexpo_core::paper::EV_MAX)?;
    paper.set_item("weight_alpha", dualexpo_core::paper::WEIGHT_ALPHA)?;
    paper.set_item("weight_beta", dualexpo_core::paper::WEIGHT_BETA)?;
    m.add("PAPER", paper)?;
    m.add("SGM_DEFAULTS", sgm::defaults(m.py())?)?;
    m.add_function(wrap_pyfunction!(pool::_after_fork_in_child, m)?)?;
    m.add_function(wrap_pyfunction!(pool::_panic_selftest, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::histogram, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::metrics_from_histogram, m)?)?;
    m.add_function(wrap_pyfunction!(control::adec_step_images, m)?)?;
    m.add_function(wrap_pyfunction!(control::adec_step_metrics, m)?)?;
    m.add_class::<control::PyAdec>()?;
    m.add_class::<control::PyAverage>()?;
    m.add_class::<control::PyGradient>()?;
    m.add_class::<control::PyFixed>()?;
    m.add_class::<formation::PyCamera>()?;
    m.add_function(wrap_pyfunction!(formation::capture, m)?)?;
    m.add_function(wrap_pyfunction!(formation::capture_stereo, m)?)?;
    m.add_function(wrap_pyfunction!(formation::standard_normal, m)?)?;
    m.add_function(wrap_pyfunction!(raycast::cast_first, m)?)?;
    m.add_function(wrap_pyfunction!(raycast::cast_any, m)?)?;
    m.add_function(wrap_pyfunction!(raycast::cast_prims_first, m)?)?;
    m.add_function(wrap_pyfunction!(raycast::cast_prims_any, m)?)?;
    m.add_function(wrap_pyfunction!(correlation::corr_volume, m)?)?;
    m.add_function(wrap_pyfunction!(correlation::corr_volume_backward, m)?)?;
    m.add_function(wrap_pyfunction!(correlation::corr_pool, m)?)?;
    m.add_function(wrap_pyfunction!(correlation::corr_pool_backward, m)?)?;
    m.add_function(wrap_pyfunction!(correlation::corr_lookup, m)?)?;
    m.add_function(wrap_pyfunction!(correlation::corr_lookup_backward, m)?)?;
    m.add_function(wrap_pyfunction!(sgm::sgm_census, m)?)?;
    m.add_function(wrap_pyfunction!(sgm::sgm_weight_map, m)?)?;
    m.add_function(wrap_pyfunction!(sgm::sgm_box_mean, m)?)?;
    m.add_function(wrap_pyfunction!(sgm::sgm_fill_holes, m)?)?;
    m.add_class::<sgm::PySgmMatcher>()?;
    Ok(())
}
