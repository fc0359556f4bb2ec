//! How ndfi's errors reach Python: the caller's mistakes as `ValueError`
//! (or `TypeError` for a keyword no call takes), a missing file as
//! `FileNotFoundError`, an interrupted bake as `KeyboardInterrupt`, and
//! everything else as `ndfi.Error`.

use std::path::Path;

use ndfi::ndf::NdfError;
use ndfi::spec::{ReadError, RenderError, SpecError};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;

create_exception!(
    ndfi,
    Error,
    PyException,
    "A failure inside ndfi: a file that cannot be read or written, or a \
     computation the options make impossible. The message is ndfi's own."
);

pub(crate) fn value_error(m: impl Into<String>) -> PyErr {
    PyValueError::new_err(m.into())
}

pub(crate) fn ndfi_error(m: impl std::fmt::Display) -> PyErr {
    Error::new_err(m.to_string())
}

/// Invalid parameters are the caller's (`ValueError`); an interrupted bake
/// is `KeyboardInterrupt`; the rest (files, formats, faults) is [`Error`].
pub(crate) fn ndf_error(e: NdfError) -> PyErr {
    match e {
        NdfError::Params(_) | NdfError::OutOfRange(_) => value_error(e.to_string()),
        NdfError::Interrupted => PyKeyboardInterrupt::new_err(e.to_string()),
        e => ndfi_error(e),
    }
}

/// An option's error in the caller's keyword: `albedo='x': why`.
pub(crate) fn spec_error(e: SpecError) -> PyErr {
    match e {
        SpecError::BadValue {
            option,
            value,
            reason,
        } => value_error(format!("{}='{value}': {reason}", py_name(&option))),
        SpecError::MissingValue { option } => {
            value_error(format!("{} needs a value", py_name(&option)))
        }
        SpecError::Invalid(m) => value_error(m),
    }
}

/// A file that cannot be read is ndfi's [`Error`]; a colouring the data
/// cannot take is the caller's.
pub(crate) fn read_error(e: ReadError) -> PyErr {
    match e {
        ReadError::Particles(e) => ndfi_error(e),
        e @ ReadError::Color { .. } => value_error(e.to_string()),
    }
}

/// A render's failure: the caller's options, or ndfi's.
pub(crate) fn render_error(e: RenderError) -> PyErr {
    match e {
        RenderError::Spec(e) => spec_error(e),
        RenderError::Ndf(e) => ndf_error(e),
        e => ndfi_error(e),
    }
}

/// The keyword of a CLI option name: `--env-rotate` is `env_rotate`.
pub(crate) fn py_name(cli: &str) -> String {
    cli.trim_start_matches("--").replace('-', "_")
}

/// A missing file is `FileNotFoundError`, as Python's own `open` raises.
pub(crate) fn check_exists(path: &Path) -> PyResult<()> {
    if path.exists() {
        Ok(())
    } else {
        Err(PyFileNotFoundError::new_err(format!(
            "{}: No such file or directory",
            path.display()
        )))
    }
}
