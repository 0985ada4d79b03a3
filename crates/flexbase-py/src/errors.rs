//! Library errors as Python exceptions, with the library's messages.
//!
//! The split follows the CLI's exit codes: bad input (arguments, files' contents, models,
//! scenarios, controller settings, a control step's inputs; exit code 2) is `ValueError`;
//! a run that fails numerically (exit code 1) is [`RunError`]; a file that cannot be read
//! is `FileNotFoundError` or `OSError`, naming the path.

use std::fmt::Display;
use std::path::Path;

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::PyErr;

pyo3::create_exception!(
    flexbase,
    RunError,
    pyo3::exceptions::PyRuntimeError,
    "A simulation or control step failed numerically (non-finite state or torque, singular \
     mass matrix); the message is the library's and names the time."
);

/// A `ValueError` with `context: error`.
pub fn input(context: impl Display, error: impl Display) -> PyErr {
    PyValueError::new_err(format!("{context}: {error}"))
}

/// A `ValueError` with `message`.
pub fn value(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// A [`RunError`] with `message`.
pub fn run(message: impl Display) -> PyErr {
    RunError::new_err(message.to_string())
}

/// Reads a text file; a missing file is `FileNotFoundError`, other failures `OSError`.
pub fn read_text(path: &Path, what: &str) -> Result<String, PyErr> {
    std::fs::read_to_string(path).map_err(|e| {
        let message = format!("cannot read {what} file `{}`: {e}", path.display());
        if e.kind() == std::io::ErrorKind::NotFound {
            PyFileNotFoundError::new_err(message)
        } else {
            PyOSError::new_err(message)
        }
    })
}
