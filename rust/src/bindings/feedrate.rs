//! `plan` and `axis_utilisation`: NumPy in, NumPy and a dict out.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::kinematics::{rows, to_array};
use super::machine::PyMachine;
use super::{guard, to_py_err};
use crate::feedrate::{self, AxisUse, Interpolation, Motion, PlanMethod};
use crate::program::{self, Flips, ProgramOptions};

fn uses_to_array<'py>(py: Python<'py>, u: &[AxisUse; 5]) -> Bound<'py, numpy::PyArray2<f64>> {
    let flat: Vec<f64> = u.iter().flat_map(|a| [a.v, a.a, a.j]).collect();
    Array2::from_shape_vec((5, 3), flat).expect("5x3").into_pyarray(py)
}

/// Plans setpoints. `cl_u` (N, 6) [x, y, z, i, j, k] per block (mm, workpiece
/// frame), `feed` (N,) per-block feed in m/min (NaN = `programmed`), `te` s.
/// `interpolation`: "spline" (C² cubic spline through the blocks, cut at
/// corners above `corner_deg`, segments deviating more than `tolerance` mm
/// from their chord kept linear) or "linear" (the G1 polyline).
/// `motion` (N,) per block 0 feed / 1 rapid (None: all feed; a rapid runs
/// at the machine's rapid rates whatever its feed); `joints`
/// (N, 2) the programmed A, C of a joint program (deg); `flips` "error" or
/// "retract"; `path_tolerance` (mm) and `axis_gate_deg` the gate on cutting
/// samples; `clearance` (mm) the retract distance (default: the machine's).
/// Returns a dict: t, s, q (n, 5), feed (m/min), motion (n,) codes (0 feed,
/// 1 rapid, 2 retract) and the report values.
#[pyfunction]
#[pyo3(signature = (machine, cl_u, feed, programmed, te=None, margin=0.98, max_iterations=80, interpolation="spline", tolerance=None, corner_deg=None, axis_tolerance_deg=None, method="auto", motion=None, joints=None, flips="error", path_tolerance=None, axis_gate_deg=None, clearance=None))]
#[allow(clippy::too_many_arguments)]
fn plan<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    cl_u: PyReadonlyArray2<'py, f64>,
    feed: PyReadonlyArray1<'py, f64>,
    programmed: f64,
    te: Option<f64>,
    margin: f64,
    max_iterations: usize,
    interpolation: &str,
    tolerance: Option<f64>,
    corner_deg: Option<f64>,
    axis_tolerance_deg: Option<f64>,
    method: &str,
    motion: Option<PyReadonlyArray1<'py, u8>>,
    joints: Option<PyReadonlyArray2<'py, f64>>,
    flips: &str,
    path_tolerance: Option<f64>,
    axis_gate_deg: Option<f64>,
    clearance: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let input = rows::<6>(&cl_u, "toolpath")?;
    let feed: Vec<f64> = feed.as_array().to_vec();
    if feed.len() != input.len() {
        return Err(PyValueError::new_err(format!("`feed` has {} values for {} blocks", feed.len(), input.len())));
    }
    let motion: Vec<Motion> = match motion {
        None => vec![Motion::Feed; input.len()],
        Some(a) => {
            let a = a.as_array();
            if a.len() != input.len() {
                return Err(PyValueError::new_err(format!(
                    "`motion` has {} values for {} blocks",
                    a.len(),
                    input.len()
                )));
            }
            a.iter()
                .enumerate()
                .map(|(k, &c)| Motion::of_block(c, k))
                .collect::<crate::Result<_>>()
                .map_err(to_py_err)?
        }
    };
    let joints: Option<Vec<[f64; 2]>> = match joints {
        None => None,
        Some(j) => {
            let j = rows::<2>(&j, "joints")?;
            if j.len() != input.len() {
                return Err(PyValueError::new_err(format!("`joints` has {} rows for {} blocks", j.len(), input.len())));
            }
            Some(j)
        }
    };
    let m = machine.inner.clone();
    let mut popts = ProgramOptions::new(&m, programmed);
    popts.flips = flips.parse::<Flips>().map_err(super::to_py_err)?;
    if let Some(t) = path_tolerance {
        popts.path_tolerance = t;
    }
    if let Some(t) = axis_gate_deg {
        popts.axis_tolerance_deg = t;
    }
    if let Some(c) = clearance {
        popts.clearance = c;
    }
    let opts = &mut popts.plan;
    if let Some(te) = te {
        opts.te = te;
    }
    opts.margin = margin;
    opts.max_iterations = max_iterations.max(1);
    opts.interpolation = interpolation.parse().map_err(to_py_err)?;
    if let Interpolation::Spline(o) = &mut opts.interpolation {
        o.tolerance = tolerance.unwrap_or(o.tolerance);
        o.corner_deg = corner_deg.unwrap_or(o.corner_deg);
        o.axis_tolerance_deg = axis_tolerance_deg.unwrap_or(o.axis_tolerance_deg);
    }
    opts.jerk_lp = method.parse::<PlanMethod>().map_err(to_py_err)?.jerk_lp();
    let pp = py.allow_threads(move || {
        guard(move || program::plan_program(&m, &input, &feed, &motion, joints.as_deref(), &popts))
    })?;
    let (sp, rep) = (pp.setpoints, pp.report);
    let d = PyDict::new(py);
    let codes: Vec<u8> = sp.motion.iter().map(|m| *m as u8).collect();
    d.set_item("motion", codes.into_pyarray(py))?;
    for (name, dev) in [("cutting", pp.cutting), ("non_cutting", pp.non_cutting)] {
        d.set_item(format!("{name}_cl_deviation"), dev.cl)?;
        d.set_item(format!("{name}_cl_row"), dev.cl_row)?;
        d.set_item(format!("{name}_axis_deviation"), dev.axis)?;
        d.set_item(format!("{name}_axis_row"), dev.axis_row)?;
    }
    d.set_item("retracts", pp.retracts)?;
    d.set_item("rotary_moves", pp.rotary_moves)?;
    d.set_item("t", sp.t.into_pyarray(py))?;
    d.set_item("s", sp.s.into_pyarray(py))?;
    d.set_item("q", to_array(py, sp.q))?;
    d.set_item("feed", sp.feed.into_pyarray(py))?;
    d.set_item("n_samples", rep.n_samples)?;
    d.set_item("te", rep.te)?;
    d.set_item("cycle_time", rep.cycle_time)?;
    d.set_item("lower_bound_time", rep.lower_bound_time)?;
    d.set_item("filter_time", rep.filter_time)?;
    d.set_item("iterations", rep.iterations)?;
    d.set_item("path_length", rep.path_length)?;
    d.set_item("stops", rep.stops)?;
    d.set_item("peaks", uses_to_array(py, &rep.utilisation))?;
    d.set_item("limits", uses_to_array(py, &rep.limits))?;
    d.set_item("interpolation", rep.interpolation)?;
    d.set_item("max_deviation", rep.max_deviation)?;
    d.set_item("max_axis_deviation", rep.max_axis_deviation)?;
    d.set_item("linear_segments", rep.linear_segments)?;
    d.set_item("corners", rep.corners)?;
    d.set_item("sections", rep.sections)?;
    d.set_item("lp_sections", rep.lp_sections)?;
    Ok(d)
}

type ArrayPair<'py> = (Bound<'py, numpy::PyArray2<f64>>, Bound<'py, numpy::PyArray2<f64>>);

/// Peak |v|, |a|, |j| per axis by (2.30) of joint setpoints `q` (N, 5) at
/// period `te`, with rest before/after when `at_rest`. Returns (peaks (5, 3),
/// limits (5, 3)) in mm or deg per s, s^2, s^3.
#[pyfunction]
#[pyo3(signature = (machine, q, te, at_rest=true))]
fn axis_utilisation<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    q: PyReadonlyArray2<'py, f64>,
    te: f64,
    at_rest: bool,
) -> PyResult<ArrayPair<'py>> {
    let input = rows::<5>(&q, "q")?;
    if !(te.is_finite() && te > 0.0) {
        return Err(PyValueError::new_err(format!("`te` must be > 0 s, got {te}")));
    }
    let m = machine.inner.clone();
    let (u, l) = py.allow_threads(move || {
        guard(move || {
            let l = crate::machine::AxisId::ALL.map(|id| {
                let a = m.axis(id);
                AxisUse { v: a.v_max_internal(), a: a.a_max_internal(), j: a.j_max_internal() }
            });
            Ok((feedrate::utilisation(&input, te, at_rest), l))
        })
    })?;
    Ok((uses_to_array(py, &u), uses_to_array(py, &l)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(axis_utilisation, m)?)?;
    Ok(())
}
