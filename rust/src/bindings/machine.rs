//! `MachineCore`: the validated machine description, shared read-only.

use std::sync::Arc;

use pyo3::prelude::*;

use super::guard;
use crate::machine::Machine;

#[pyclass(name = "MachineCore", module = "oga_rs._core", frozen)]
#[derive(Clone)]
pub struct PyMachine {
    pub inner: Arc<Machine>,
}

#[pymethods]
impl PyMachine {
    /// Parse and validate a machine TOML text (ValueError names the field).
    #[staticmethod]
    fn from_toml_str(text: &str) -> PyResult<Self> {
        let text = text.to_owned();
        let m = guard(move || Machine::from_toml_str(&text))?;
        Ok(PyMachine { inner: Arc::new(m) })
    }

    /// The bundled Mikron UCP 710.
    #[staticmethod]
    fn mikron_ucp710() -> PyResult<Self> {
        let m = guard(|| Machine::from_toml_str(crate::machine::MIKRON_UCP710_TOML))?;
        Ok(PyMachine { inner: Arc::new(m) })
    }

    /// All values as TOML text (lossless round trip of every value).
    fn to_toml_str(&self) -> PyResult<String> {
        let m = self.inner.clone();
        guard(move || m.to_toml_string())
    }

    /// A copy with some values replaced: `{"axes.Y.velocity_pi.kp": 0.7, ...}`.
    /// Validated like a file; unknown paths are an error.
    fn with_values(&self, values: Vec<(String, f64)>) -> PyResult<Self> {
        let m = self.inner.clone();
        let out = guard(move || m.with_values(&values))?;
        Ok(PyMachine { inner: Arc::new(out) })
    }

    fn __eq__(&self, other: &PyMachine) -> bool {
        *self.inner == *other.inner
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMachine>()?;
    Ok(())
}
