//! Drive simulation bindings: arrays in, arrays out, GIL released.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::guard;
use super::machine::PyMachine;
use crate::drive::{self, AxisInput, DriveOptions, Schedule};
use crate::machine::AxisId;

/// Simulates axes in parallel. `axes[i]` is the axis name of `x_refs[i]`, and
/// `kp[i]`, `kf[i]`, `kg[i]` its per-sample gain schedules (same length).
/// Returns one dict of arrays per axis.
#[pyfunction]
#[pyo3(signature = (machine, te, axes, x_refs, kp, kf, kg, friction=true, saturate_current=true, gravity=true, record_currents=false))]
#[allow(clippy::too_many_arguments)]
fn simulate_axes<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    te: f64,
    axes: Vec<String>,
    x_refs: Vec<PyReadonlyArray1<'py, f64>>,
    kp: Vec<PyReadonlyArray1<'py, f64>>,
    kf: Vec<PyReadonlyArray1<'py, f64>>,
    kg: Vec<PyReadonlyArray1<'py, f64>>,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
    record_currents: bool,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let n = axes.len();
    if x_refs.len() != n || kp.len() != n || kf.len() != n || kg.len() != n {
        return Err(pyo3::exceptions::PyValueError::new_err("axes, x_refs, kp, kf, kg must have the same length"));
    }
    let ids: Vec<AxisId> =
        axes.iter().map(|a| machine.inner.axis_id(a)).collect::<crate::Result<_>>().map_err(super::to_py_err)?;
    let own = |v: &Vec<PyReadonlyArray1<'py, f64>>| -> PyResult<Vec<Vec<f64>>> {
        v.iter().map(|a| Ok(a.as_slice()?.to_vec())).collect()
    };
    let (xr, p, f, g) = (own(&x_refs)?, own(&kp)?, own(&kf)?, own(&kg)?);
    let m = machine.inner.clone();
    let options = DriveOptions { friction, saturate_current, gravity };
    let responses = py.allow_threads(move || {
        guard(move || {
            let inputs: Vec<AxisInput> = (0..n)
                .map(|i| AxisInput {
                    axis: ids[i],
                    x_ref: &xr[i],
                    kp: Schedule::PerSample(&p[i]),
                    kf: Schedule::PerSample(&f[i]),
                    kg: Schedule::PerSample(&g[i]),
                })
                .collect();
            drive::simulate_axes_traced(&m, te, &inputs, options, record_currents)
        })
    })?;
    responses.into_iter().map(|r| response_dict(py, r)).collect()
}

/// Velocity-loop step response sampled at `te` (see `drive::velocity_step_response`).
#[pyfunction]
#[pyo3(signature = (machine, axis, amplitude, te, duration, friction=true, saturate_current=true, gravity=true))]
#[allow(clippy::too_many_arguments)]
fn velocity_step_response<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    axis: &str,
    amplitude: f64,
    te: f64,
    duration: f64,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let id = machine.inner.axis_id(axis).map_err(super::to_py_err)?;
    let m = machine.inner.clone();
    let options = DriveOptions { friction, saturate_current, gravity };
    let out = py.allow_threads(move || {
        guard(move || drive::velocity_step_response(&m, id, amplitude, te, duration, options))
    })?;
    Ok(out.into_pyarray(py))
}

fn response_dict<'py>(py: Python<'py>, r: drive::AxisResponse) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("x", r.x.into_pyarray(py))?;
    d.set_item("vel", r.vel.into_pyarray(py))?;
    d.set_item("acc", r.acc.into_pyarray(py))?;
    d.set_item("jerk", r.jerk.into_pyarray(py))?;
    d.set_item("command", r.command.into_pyarray(py))?;
    d.set_item("i_abs_max", r.i_abs_max.into_pyarray(py))?;
    d.set_item("di_abs_max", r.di_abs_max.into_pyarray(py))?;
    d.set_item("i_util_max", r.i_util_max.into_pyarray(py))?;
    if let Some(trace) = r.current_trace {
        d.set_item("current", trace.into_pyarray(py))?;
    }
    Ok(d)
}

/// Simulates axes in parallel under the RST position controller (Fig 4.15):
/// `rst_r[i]`, `rst_s[i]`, `rst_t[i]`, `t_first_power[i]` the law of axis
/// `axes[i]`, `kg[i]` its per-sample global gain after the controller.
#[pyfunction]
#[pyo3(signature = (machine, te, axes, x_refs, rst_r, rst_s, rst_t, t_first_power, kg, friction=true, saturate_current=true, gravity=true))]
#[allow(clippy::too_many_arguments)]
fn simulate_axes_rst<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    te: f64,
    axes: Vec<String>,
    x_refs: Vec<PyReadonlyArray1<'py, f64>>,
    rst_r: Vec<PyReadonlyArray1<'py, f64>>,
    rst_s: Vec<PyReadonlyArray1<'py, f64>>,
    rst_t: Vec<PyReadonlyArray1<'py, f64>>,
    t_first_power: Vec<i32>,
    kg: Vec<PyReadonlyArray1<'py, f64>>,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    use crate::position_controller::{simulate_axes_rst as sim, RstAxisInput, RstLaw};
    let n = axes.len();
    if x_refs.len() != n
        || rst_r.len() != n
        || rst_s.len() != n
        || rst_t.len() != n
        || t_first_power.len() != n
        || kg.len() != n
    {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "axes, x_refs, rst_r, rst_s, rst_t, t_first_power, kg must have the same length",
        ));
    }
    let ids: Vec<AxisId> =
        axes.iter().map(|a| machine.inner.axis_id(a)).collect::<crate::Result<_>>().map_err(super::to_py_err)?;
    let own = |v: &Vec<PyReadonlyArray1<'py, f64>>| -> PyResult<Vec<Vec<f64>>> {
        v.iter().map(|a| Ok(a.as_slice()?.to_vec())).collect()
    };
    let (xr, r, s, t, g) = (own(&x_refs)?, own(&rst_r)?, own(&rst_s)?, own(&rst_t)?, own(&kg)?);
    let laws: Vec<RstLaw> = (0..n)
        .map(|i| RstLaw::new(r[i].clone(), s[i].clone(), t[i].clone(), t_first_power[i]))
        .collect::<crate::Result<_>>()
        .map_err(super::to_py_err)?;
    let m = machine.inner.clone();
    let options = DriveOptions { friction, saturate_current, gravity };
    let responses = py.allow_threads(move || {
        guard(move || {
            let inputs: Vec<RstAxisInput> = (0..n)
                .map(|i| RstAxisInput { axis: ids[i], x_ref: &xr[i], law: &laws[i], kg: Schedule::PerSample(&g[i]) })
                .collect();
            sim(&m, te, &inputs, options)
        })
    })?;
    responses.into_iter().map(|r| response_dict(py, r)).collect()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate_axes_rst, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_axes, m)?)?;
    m.add_function(wrap_pyfunction!(velocity_step_response, m)?)?;
    Ok(())
}
