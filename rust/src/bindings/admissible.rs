//! Bindings of `crate::admissible`: K^F,max (2.42)–(2.43) and (4.4).

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::guard;
use super::machine::PyMachine;
use crate::admissible::{self, KfSearch};
use crate::drive::DriveOptions;

/// K^F,max of one axis. Returns (kf_max, dict of per-K^P columns).
#[pyfunction]
#[pyo3(signature = (machine, axis, te, x_ref, kp_values, kf_step, kf_limit, friction=true, saturate_current=true, gravity=true, search="bisect"))]
#[allow(clippy::too_many_arguments)]
fn kf_max<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    axis: &str,
    te: f64,
    x_ref: PyReadonlyArray1<'py, f64>,
    kp_values: PyReadonlyArray1<'py, f64>,
    kf_step: f64,
    kf_limit: f64,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
    search: &str,
) -> PyResult<(f64, Bound<'py, PyDict>)> {
    let id = machine.inner.axis_id(axis).map_err(super::to_py_err)?;
    let search: KfSearch = search.parse().map_err(super::to_py_err)?;
    let (x, kp) = (x_ref.as_slice()?.to_vec(), kp_values.as_slice()?.to_vec());
    let m = machine.inner.clone();
    let options = DriveOptions { friction, saturate_current, gravity };
    let res = py.allow_threads(move || {
        guard(move || admissible::kf_max(&m, id, te, &x, &kp, kf_step, kf_limit, options, search))
    })?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&admissible::KfRow) -> f64| -> Vec<f64> { res.rows.iter().map(f).collect() };
    d.set_item("kp", col(&|r| r.kp).into_pyarray(py))?;
    d.set_item("kf_max", col(&|r| r.kf_max).into_pyarray(py))?;
    const NAMES: [&str; 5] = ["v", "a", "j", "i", "di"];
    let binding: Vec<Option<&str>> = res.rows.iter().map(|r| r.binding.map(|i| NAMES[i])).collect();
    d.set_item("binding", binding)?;
    for (i, name) in NAMES.iter().enumerate() {
        d.set_item(format!("base_{name}_util"), col(&|r| r.base.as_array()[i]).into_pyarray(py))?;
    }
    for (i, name) in NAMES[..3].iter().enumerate() {
        d.set_item(format!("base_reversal_{name}_util"), col(&|r| r.base_reversal.as_array()[i]).into_pyarray(py))?;
    }
    let count =
        |f: &dyn Fn(&admissible::KfRow) -> usize| -> Vec<i64> { res.rows.iter().map(|r| f(r) as i64).collect() };
    d.set_item("base_reversal_violations", count(&|r| r.base_reversal_violations).into_pyarray(py))?;
    d.set_item("reversal_violations", count(&|r| r.reversal_violations).into_pyarray(py))?;
    d.set_item("simulations", res.rows.iter().map(|r| r.simulations as i64).collect::<Vec<_>>().into_pyarray(py))?;
    Ok((res.kf_max, d))
}

/// (4.4): min(kp_max/kp_star, kf_max/kf_star).
#[pyfunction]
fn global_gain_max(kp_max: f64, kf_max: f64, kp_star: f64, kf_star: f64) -> PyResult<f64> {
    admissible::global_gain_max(kp_max, kf_max, kp_star, kf_star).map_err(super::to_py_err)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(kf_max, m)?)?;
    m.add_function(wrap_pyfunction!(global_gain_max, m)?)?;
    Ok(())
}
