//! The one error type of the core. Every variant names the argument at fault.

/// What went wrong, and with which argument.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// An array had the wrong number of dimensions, channels or size.
    #[error("{arg}: expected {expected}, got {got}")]
    Shape {
        arg: String,
        expected: String,
        got: String,
    },
    /// A value (a parameter or a pixel) was outside its valid range, or not finite.
    #[error("{arg}: expected {expected}, got {got}")]
    Value {
        arg: String,
        expected: String,
        got: String,
    },
    /// An output (or a working copy) too large to allocate: `bytes` None when its size overflows.
    #[error("{arg}: cannot allocate {}", match .bytes { Some(b) => format!("{b} bytes"), None => "more than the address space".to_owned() })]
    Memory { arg: String, bytes: Option<usize> },
    /// A bug: a panic caught at the boundary instead of unwinding into the caller.
    #[error("internal error in {arg}: {what} (a bug: please report it)")]
    Internal { arg: String, what: String },
}

impl Error {
    pub fn shape(arg: &str, expected: impl Into<String>, got: impl Into<String>) -> Self {
        Error::Shape {
            arg: arg.to_owned(),
            expected: expected.into(),
            got: got.into(),
        }
    }

    pub fn value(arg: &str, expected: impl Into<String>, got: impl std::fmt::Display) -> Self {
        Error::Value {
            arg: arg.to_owned(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// The argument this error names.
    pub fn arg(&self) -> &str {
        match self {
            Error::Shape { arg, .. }
            | Error::Value { arg, .. }
            | Error::Memory { arg, .. }
            | Error::Internal { arg, .. } => arg,
        }
    }

    /// The same error, naming `arg` instead (callers that pass an image under another name).
    pub fn renamed(self, arg: &str) -> Self {
        match self {
            Error::Shape { expected, got, .. } => Error::Shape {
                arg: arg.to_owned(),
                expected,
                got,
            },
            Error::Value { expected, got, .. } => Error::Value {
                arg: arg.to_owned(),
                expected,
                got,
            },
            Error::Memory { bytes, .. } => Error::Memory {
                arg: arg.to_owned(),
                bytes,
            },
            Error::Internal { what, .. } => Error::Internal {
                arg: arg.to_owned(),
                what,
            },
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// A vector of `dims`' product copies of `v`, allocated fallibly: a size that overflows or memory
/// that cannot be had is an `Error::Memory` naming `arg`, never an abort.
pub fn alloc<T: Clone>(arg: &str, dims: &[usize], v: T) -> Result<Vec<T>> {
    let mut out = reserve(arg, dims)?;
    out.resize(out.capacity().min(dims.iter().product()), v);
    Ok(out)
}

/// An empty vector with room for `dims`' product elements, allocated fallibly (see `alloc`).
pub fn reserve<T>(arg: &str, dims: &[usize]) -> Result<Vec<T>> {
    let n = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    let bytes = n.and_then(|n| n.checked_mul(std::mem::size_of::<T>().max(1)));
    let (n, bytes) = match (n, bytes) {
        (Some(n), Some(b)) if b <= isize::MAX as usize => (n, b),
        _ => {
            return Err(Error::Memory {
                arg: arg.to_owned(),
                bytes: None,
            })
        }
    };
    let mut out = Vec::new();
    out.try_reserve_exact(n).map_err(|_| Error::Memory {
        arg: arg.to_owned(),
        bytes: Some(bytes),
    })?;
    Ok(out)
}

/// `Ok(x)` if `x` is finite, else an error naming `arg`.
pub(crate) fn finite(arg: &str, x: f64) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::value(arg, "a finite number", x))
    }
}

/// `Ok(x)` if `lo <= x <= hi` (and finite), else an error naming `arg`.
pub(crate) fn in_range(arg: &str, x: f64, lo: f64, hi: f64) -> Result<f64> {
    if x.is_finite() && x >= lo && x <= hi {
        Ok(x)
    } else {
        // The open ends say so in words, not as 309-digit float limits.
        let expected = match (lo == f64::MIN_POSITIVE, hi == f64::MAX) {
            (_, true) => format!("a finite number >= {lo}"),
            (true, false) => format!("a number in (0, {hi}]"),
            (false, false) => format!("a number in [{lo}, {hi}]"),
        };
        Err(Error::value(arg, expected, x))
    }
}

/// `Ok(x)` if `x > 0` (and finite), else an error naming `arg`.
pub(crate) fn positive(arg: &str, x: f64) -> Result<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(Error::value(arg, "a finite number > 0", x))
    }
}
