//! `MachineCore`: the validated machine description, shared read-only.

use std::sync::Arc;

use pyo3::prelude::*;

use super::guard;
use crate::friction::FrictionVariant;
use crate::machine::{Machine, MachineSetting};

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

    /// A copy with every axis switched to a friction variant: "stiction",
    /// "compensated" or "regularised" (ValueError names a bad one).
    fn with_friction_variant(&self, variant: &str) -> PyResult<Self> {
        let m = self.inner.clone();
        let variant = variant.to_owned();
        let out = guard(move || Ok(m.with_friction_variant(variant.parse::<FrictionVariant>()?)))?;
        Ok(PyMachine { inner: Arc::new(out) })
    }

    /// A copy with some text or switch values replaced, e.g.
    /// `{"axes.Y.friction.law": "regularised"}` or a `bool` for `enabled`.
    fn with_settings(&self, values: Vec<(String, Setting)>) -> PyResult<Self> {
        let m = self.inner.clone();
        let values: Vec<(String, MachineSetting)> = values.into_iter().map(|(k, v)| (k, v.into())).collect();
        let out = guard(move || m.with_settings(&values))?;
        Ok(PyMachine { inner: Arc::new(out) })
    }

    /// V^max, A^max, J^max of one axis in axis units per second, s², s³ (mm or deg).
    fn limits_internal(&self, axis: &str) -> PyResult<(f64, f64, f64)> {
        let ax = self.inner.axis(self.inner.axis_id(axis).map_err(super::to_py_err)?);
        Ok((ax.v_max_internal(), ax.a_max_internal(), ax.j_max_internal()))
    }

    /// ΔI^max = k_I·I^n of (2.38), A per current-loop sample.
    fn current_increment_limit(&self, axis: &str) -> PyResult<f64> {
        Ok(self.inner.axis(self.inner.axis_id(axis).map_err(super::to_py_err)?).current_increment_limit())
    }

    fn __eq__(&self, other: &PyMachine) -> bool {
        *self.inner == *other.inner
    }
}

/// A text or on/off machine value handed over from Python.
#[derive(FromPyObject)]
pub enum Setting {
    Switch(bool),
    Text(String),
}

impl From<Setting> for MachineSetting {
    fn from(s: Setting) -> Self {
        match s {
            Setting::Switch(b) => MachineSetting::Switch(b),
            Setting::Text(t) => MachineSetting::Text(t),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMachine>()?;
    Ok(())
}
