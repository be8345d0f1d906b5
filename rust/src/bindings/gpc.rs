//! Bindings of `crate::gpc`. An RST controller crosses as one tuple
//! [`RstArg`]: its three coefficient arrays plus `t_first_power`.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use super::guard;
use super::linear::{arr, vec, Arr};
use crate::gpc::{self, Rst};

/// An RST law as Python passes it: `(r, s, t, t_first_power)` (`gpc.RST._core_args`).
pub(super) type RstArg<'py> = (PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, i32);

/// A GPC design problem as Python passes it: the model A, B, C (coefficients
/// in q⁻¹) and the horizons N1, N2, Nu (`gpc._design_spec`).
type GpcSpec<'py> =
    (PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>, usize, usize, usize);

fn rst_from((r, s, t, t_first_power): &RstArg<'_>) -> Rst {
    Rst { r: vec(r), s: vec(s), t: vec(t), t_first_power: *t_first_power, k: Vec::new(), delta_cancelled: 0 }
}

#[pyfunction]
fn gpc_design<'py>(
    py: Python<'py>,
    spec: GpcSpec<'py>,
    lam: f64,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>, i32, Arr<'py>, usize)> {
    let (a, b, c, n1, n2, nu) = spec;
    let (a, b, c) = (vec(&a), vec(&b), vec(&c));
    let rst = py.allow_threads(move || guard(move || gpc::design(&a, &b, &c, n1, n2, nu, lam)))?;
    Ok((arr(py, rst.r), arr(py, rst.s), arr(py, rst.t), rst.t_first_power, arr(py, rst.k), rst.delta_cancelled))
}

#[pyfunction]
fn gpc_loop_tf<'py>(
    py: Python<'py>,
    rst: RstArg<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Arr<'py>, Arr<'py>)> {
    let rst = rst_from(&rst);
    let (a, b) = (vec(&a), vec(&b));
    let (n, d) = guard(move || gpc::loop_tf(&rst, &a, &b))?;
    Ok((arr(py, n), arr(py, d)))
}

#[pyfunction]
fn gpc_margins<'py>(
    py: Python<'py>,
    rst: RstArg<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    dt: f64,
    k_global: f64,
) -> PyResult<(f64, f64, f64, f64, bool)> {
    let rst = rst_from(&rst);
    let (a, b) = (vec(&a), vec(&b));
    py.allow_threads(move || {
        guard(move || {
            let m = gpc::margins(&rst, &a, &b, dt, k_global)?;
            let stable = crate::linear::is_stable_poly(&gpc::closed_loop_poly(&rst, &a, &b, k_global)?);
            Ok((m.gm_db, m.pm_deg, m.w_gm, m.w_pm, stable))
        })
    })
}

#[pyfunction]
fn gpc_closed_loop_stable(
    rst: RstArg<'_>,
    a: PyReadonlyArray1<'_, f64>,
    b: PyReadonlyArray1<'_, f64>,
    k_global: f64,
) -> PyResult<bool> {
    let rst = rst_from(&rst);
    let (a, b) = (vec(&a), vec(&b));
    guard(move || Ok(crate::linear::is_stable_poly(&gpc::closed_loop_poly(&rst, &a, &b, k_global)?)))
}

#[pyfunction]
#[pyo3(signature = (rst, a, b, w, k_global=1.0, d_in=None))]
fn gpc_simulate<'py>(
    py: Python<'py>,
    rst: RstArg<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    w: PyReadonlyArray1<'py, f64>,
    k_global: f64,
    d_in: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<(Arr<'py>, Arr<'py>)> {
    let rst = rst_from(&rst);
    let (a, b, w) = (vec(&a), vec(&b), vec(&w));
    let d = d_in.as_ref().map(vec);
    let (y, u) = py.allow_threads(move || guard(move || gpc::simulate(&rst, &a, &b, &w, k_global, d.as_deref())))?;
    Ok((arr(py, y), arr(py, u)))
}

type SweepOut<'py> = (Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, Bound<'py, PyArray1<bool>>, Arr<'py>, Arr<'py>);

#[pyfunction]
fn gpc_lambda_sweep<'py>(
    py: Python<'py>,
    spec: GpcSpec<'py>,
    lams: PyReadonlyArray1<'py, f64>,
    dt: f64,
) -> PyResult<SweepOut<'py>> {
    let (a, b, c, n1, n2, nu) = spec;
    let (a, b, c, lams) = (vec(&a), vec(&b), vec(&c), vec(&lams));
    let rows = py.allow_threads(move || guard(move || gpc::lambda_sweep(&a, &b, &c, n1, n2, nu, &lams, dt)))?;
    let col = |f: &dyn Fn(&gpc::SweepRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    Ok((
        arr(py, col(&|r| r.lam)),
        arr(py, col(&|r| r.margins.gm_db)),
        arr(py, col(&|r| r.margins.pm_deg)),
        arr(py, col(&|r| r.margins.w_gm)),
        arr(py, col(&|r| r.margins.w_pm)),
        rows.iter().map(|r| r.stable).collect::<Vec<bool>>().into_pyarray(py),
        arr(py, col(&|r| r.r1)),
        arr(py, col(&|r| r.t1)),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(gpc_design, m)?)?;
    m.add_function(wrap_pyfunction!(gpc_loop_tf, m)?)?;
    m.add_function(wrap_pyfunction!(gpc_margins, m)?)?;
    m.add_function(wrap_pyfunction!(gpc_closed_loop_stable, m)?)?;
    m.add_function(wrap_pyfunction!(gpc_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(gpc_lambda_sweep, m)?)?;
    Ok(())
}
