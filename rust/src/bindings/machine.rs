//! `MachineCore`: the validated machine description, shared read-only.

use std::sync::Arc;

use pyo3::prelude::*;

use super::guard;
use crate::errors::OgaError;
use crate::machine::{AxisId, Machine};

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
        let out = guard(move || {
            let text = m.to_toml_string()?;
            let mut doc: toml::Value = toml::from_str(&text).map_err(|e| OgaError::MachineToml(e.to_string()))?;
            for (path, v) in &values {
                set_path(&mut doc, path, *v)?;
            }
            let text = toml::to_string(&doc).map_err(|e| OgaError::MachineToml(e.to_string()))?;
            Machine::from_toml_str(&text)
        })?;
        Ok(PyMachine { inner: Arc::new(out) })
    }

    /// V^max, A^max, J^max of one axis in axis units per second, s², s³ (mm or deg).
    fn limits_internal(&self, axis: &str) -> PyResult<(f64, f64, f64)> {
        let ax = self.inner.axis(AxisId::parse(axis).map_err(super::to_py_err)?);
        Ok((ax.v_max_internal(), ax.a_max_internal(), ax.j_max_internal()))
    }

    /// ΔI^max = k_I·I^n of (2.38), A per current-loop sample.
    fn current_increment_limit(&self, axis: &str) -> PyResult<f64> {
        Ok(self.inner.axis(AxisId::parse(axis).map_err(super::to_py_err)?).current_increment_limit())
    }

    fn __eq__(&self, other: &PyMachine) -> bool {
        *self.inner == *other.inner
    }
}

fn set_path(doc: &mut toml::Value, path: &str, v: f64) -> crate::Result<()> {
    let mut cur = doc;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, key) in parts.iter().enumerate() {
        let (name, index) = match key.find('[') {
            Some(p) => {
                let idx: usize =
                    key[p + 1..].trim_end_matches(']').parse().map_err(|_| OgaError::field(path, "bad index"))?;
                (&key[..p], Some(idx))
            }
            None => (*key, None),
        };
        let table = cur.as_table_mut().ok_or_else(|| OgaError::field(path, "not a table"))?;
        let next = table.get_mut(name).ok_or_else(|| OgaError::field(path, format!("unknown field `{name}`")))?;
        cur = match index {
            Some(idx) => next
                .as_array_mut()
                .and_then(|a| a.get_mut(idx))
                .ok_or_else(|| OgaError::field(path, "index out of range"))?,
            None => next,
        };
        if i == parts.len() - 1 {
            if !cur.is_float() && !cur.is_integer() {
                return Err(OgaError::field(path, "not a numeric field"));
            }
            *cur = toml::Value::Float(v);
        }
    }
    Ok(())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMachine>()?;
    Ok(())
}
