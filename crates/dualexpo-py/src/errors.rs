//! Errors: one place maps core errors (and binding-level type errors) to dualexpo.errors. The
//! exception classes are imported once (pyo3 caches them), not looked up by name at every raise.

use dualexpo_core::Error as CoreError;
use pyo3::prelude::*;

pyo3::import_exception!(dualexpo.errors, ShapeError);
pyo3::import_exception!(dualexpo.errors, InvalidValueError);
pyo3::import_exception!(dualexpo.errors, DTypeError);
pyo3::import_exception!(dualexpo.errors, DualExpoError);

pub fn core_err(e: CoreError) -> PyErr {
    match e {
        CoreError::Shape { .. } => ShapeError::new_err(e.to_string()),
        CoreError::Value { .. } => InvalidValueError::new_err(e.to_string()),
        CoreError::Memory { .. } => pyo3::exceptions::PyMemoryError::new_err(e.to_string()),
        CoreError::Internal { .. } => DualExpoError::new_err(e.to_string()),
    }
}

pub fn dtype_err(arg: &str, expected: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    let got = match obj.getattr("dtype") {
        Ok(d) => format!(
            "dtype {}",
            d.str().map(|s| s.to_string()).unwrap_or_default()
        ),
        Err(_) => obj
            .get_type()
            .name()
            .map(|s| s.to_string())
            .unwrap_or_default(),
    };
    DTypeError::new_err(format!("{arg}: expected {expected}, got {got}"))
}

pub trait OrRaise<T> {
    fn or_raise(self, arg: &str) -> PyResult<T>;
}

impl<T> OrRaise<T> for dualexpo_core::Result<T> {
    /// Maps a core error, renaming a generic "img"/"radiance" argument to the caller's name.
    fn or_raise(self, arg: &str) -> PyResult<T> {
        self.map_err(|e| {
            let e = if matches!(e.arg(), "img" | "radiance") {
                e.renamed(arg)
            } else {
                e
            };
            core_err(e)
        })
    }
}
