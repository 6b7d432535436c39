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

/// A non-negative integer argument `arg` that fits `T`: a negative or too large one is an
/// InvalidValueError naming the argument (pyo3's own conversion raises a bare OverflowError, "can't
/// convert negative int to unsigned", naming nothing), anything else a DTypeError.
pub fn nat<T: TryFrom<u64>>(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<T> {
    let max = match T::try_from(u64::MAX) {
        Ok(_) => u64::MAX,
        Err(_) => (0..64)
            .rev()
            .map(|b| (1u64 << b) - 1)
            .find(|&m| T::try_from(m).is_ok())
            .unwrap_or(0),
    };
    let range = || {
        let want = if max == u64::MAX {
            "an integer >= 0".to_owned()
        } else {
            format!("an integer in [0, {max}]")
        };
        InvalidValueError::new_err(format!("{arg}: expected {want}, got {obj}"))
    };
    if obj.is_instance_of::<pyo3::types::PyBool>() {
        return Err(dtype_err(arg, "an integer", obj));
    }
    match obj.extract::<u64>() {
        Ok(v) => T::try_from(v).map_err(|_| range()),
        Err(_) if obj.extract::<i64>().is_ok() || obj.call_method0("__index__").is_ok() => {
            Err(range())
        }
        Err(_) => Err(dtype_err(arg, "an integer", obj)),
    }
}

/// The named argument converters of `nat`, for `#[pyo3(from_py_with = ...)]`.
macro_rules! nat_args {
    ($($f:ident: $t:ty = $name:literal),* $(,)?) => {$(
        pub fn $f(obj: &Bound<'_, PyAny>) -> PyResult<$t> {
            nat::<$t>($name, obj)
        }
    )*};
}

nat_args!(
    stride_arg: usize = "stride",
    seed_arg: u64 = "seed",
    view_arg: u64 = "view",
    max_disp_arg: usize = "max_disp",
    radius_arg: usize = "radius",
    disp_arg: usize = "disp",
);

/// `bits`: None or an integer in [0, 2^32).
pub fn bits_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<u32>> {
    if obj.is_none() {
        return Ok(None);
    }
    nat::<u32>("bits", obj).map(Some)
}

/// `bits` where it is required.
pub fn bits_required_arg(obj: &Bound<'_, PyAny>) -> PyResult<u32> {
    nat::<u32>("bits", obj)
}

/// `roi`: None or (y, x, height, width) of non-negative integers.
pub fn roi_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<(usize, usize, usize, usize)>> {
    if obj.is_none() {
        return Ok(None);
    }
    let items: Vec<Bound<'_, PyAny>> = obj
        .try_iter()
        .and_then(|it| it.collect::<PyResult<Vec<_>>>())
        .map_err(|_| dtype_err("roi", "(y, x, height, width) integers or None", obj))?;
    if items.len() != 4 {
        return Err(InvalidValueError::new_err(format!(
            "roi: expected (y, x, height, width), got {} values",
            items.len()
        )));
    }
    let v: Vec<usize> = items
        .iter()
        .map(|o| nat::<usize>("roi", o))
        .collect::<PyResult<_>>()?;
    Ok(Some((v[0], v[1], v[2], v[3])))
}

/// `shape`: a sequence of non-negative integers.
pub fn shape_arg(obj: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
    obj.try_iter()
        .map_err(|_| dtype_err("shape", "a sequence of integers", obj))?
        .map(|o| o.and_then(|o| nat::<usize>("shape", &o)))
        .collect()
}
