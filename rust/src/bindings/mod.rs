//! PyO3 bindings: convert, validate, release the GIL, call the core. Nothing
//! numerical lives here. Each concept has its own file; `register` adds them.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::errors::OgaError;

mod admissible;
mod constraints;
mod contour;
mod drive;
mod feedrate;
mod gpc;
mod kinematics;
mod linear;
mod machine;
mod search;
mod toolpath_rows;

/// Core errors become `ValueError` with the core's message (field, sample...);
/// a cancelled computation becomes `KeyboardInterrupt`.
pub(crate) fn to_py_err(e: OgaError) -> PyErr {
    match e {
        OgaError::Cancelled => pyo3::exceptions::PyKeyboardInterrupt::new_err("cancelled"),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// (done, total) steps of the running search (polled from Python).
#[pyfunction]
fn progress() -> (u64, u64) {
    crate::progress::get()
}

/// Asks the running search to stop at its next decision.
#[pyfunction]
fn cancel() {
    crate::progress::request_cancel()
}

/// Runs `f`, turning a Rust panic into a Python `RuntimeError` so that no panic
/// ever unwinds into the interpreter.
pub(crate) fn guard<T>(f: impl FnOnce() -> crate::Result<T> + std::panic::UnwindSafe) -> PyResult<T> {
    match std::panic::catch_unwind(f) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py_err(e)),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(PyRuntimeError::new_err(format!("internal error in the oga-rs core (please report): {msg}")))
        }
    }
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(progress, m)?)?;
    m.add_function(wrap_pyfunction!(cancel, m)?)?;
    machine::register(m)?;
    drive::register(m)?;
    constraints::register(m)?;
    admissible::register(m)?;
    linear::register(m)?;
    gpc::register(m)?;
    kinematics::register(m)?;
    feedrate::register(m)?;
    contour::register(m)?;
    search::register(m)?;
    toolpath_rows::register(m)?;
    Ok(())
}
