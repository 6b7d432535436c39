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
            Error::Shape { arg, .. } | Error::Value { arg, .. } => arg,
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
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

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
