//! Search bindings: best fixed gains, OGA(a), OGA(b). Arrays in, dict out,
//! GIL released for the whole search.

use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::contour::PyContourReference;
use super::guard;
use super::machine::PyMachine;
use crate::axis_loop::RstLoop;
use crate::best_fixed::{best_fixed, FixedGridAxis, FixedGridConfig};
use crate::drive::AxisDrive;
use crate::drive::{DriveOptions, Gains};
use crate::errors::OgaError;
use crate::machine::AxisId;
use crate::objective::ContourObjective;
use crate::oga::{oga_a, oga_a_loops, oga_b, oga_b_loops, Combination, Decide, Grid, Method, Mode, SearchAxis, Tuned};
use crate::optimise::{optimise, OptimiseConfig, Placement, Rule, Term};
use crate::position_controller::RstLaw;

fn joints(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 5]>> {
    let v = a.as_array();
    if v.ncols() != 5 {
        return Err(super::to_py_err(OgaError::input(
            name,
            format!("must have 5 columns X, Y, Z, A, C, got {}", v.ncols()),
        )));
    }
    Ok(v.rows().into_iter().map(|r| [r[0], r[1], r[2], r[3], r[4]]).collect())
}

fn rows<const W: usize>(name: &str, a: &PyReadonlyArray2<'_, f64>, n: usize) -> PyResult<Vec<[f64; W]>> {
    let v = a.as_array();
    if v.ncols() != W || v.nrows() != n {
        return Err(super::to_py_err(OgaError::input(
            name,
            format!("must have shape ({n}, {W}), got ({}, {})", v.nrows(), v.ncols()),
        )));
    }
    Ok(v.rows().into_iter().map(|r| std::array::from_fn(|i| r[i])).collect())
}

fn parse_axes(
    machine: &crate::machine::Machine,
    axes: &[String],
    tuned: &[String],
) -> PyResult<(Vec<AxisId>, Vec<Tuned>)> {
    let ids = axes.iter().map(|a| machine.axis_id(a)).collect::<crate::Result<_>>().map_err(super::to_py_err)?;
    let tunes = tuned.iter().map(|t| t.parse()).collect::<crate::Result<_>>().map_err(super::to_py_err)?;
    Ok((ids, tunes))
}

/// The setpoint sequence of each axis, from the (N, 5) joint rows.
fn axis_columns(ids: &[AxisId], q: &[[f64; 5]]) -> Vec<Vec<f64>> {
    ids.iter().map(|id| q.iter().map(|p| p[id.index()]).collect()).collect()
}

/// The per-axis schedules and positions every search returns, as NumPy arrays.
fn schedule_dict<'py>(
    py: Python<'py>,
    kp: Vec<Vec<f64>>,
    kf: Vec<Vec<f64>>,
    kg: Vec<Vec<f64>>,
    x: Vec<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, v) in [("kp", kp), ("kf", kf), ("kg", kg), ("x", x)] {
        d.set_item(key, v.into_iter().map(|a| a.into_pyarray(py)).collect::<Vec<_>>())?;
    }
    Ok(d)
}

/// One RST law per axis.
type RstArgs<'py> = Vec<super::gpc::RstArg<'py>>;

/// OGA(a) (`method="a"`, horizon `starts`, `k_l`) or OGA(b) (`method="b"`, `horizon`)
/// on the P + FFW loop, or with `rst` (one law per axis) on the RST loop of Fig 4.15.
#[pyfunction]
#[pyo3(signature = (machine, reference, te, joints_ref, axes, tuned, initial, kp_range, kf_range, kg_range, lambdas, p0, t0, method, horizon=25, starts=vec![], k_l=0.3, brute_force=false, friction=true, saturate_current=true, gravity=true, rst=None, combination="auto", exhaustive_limit=crate::oga::EXHAUSTIVE_LIMIT, pairs=true, pair_screen=crate::oga::PAIR_SCREEN_TOP, gap_check=false))]
#[allow(clippy::too_many_arguments)]
fn search_oga<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    reference: &PyContourReference,
    te: f64,
    joints_ref: PyReadonlyArray2<'py, f64>,
    axes: Vec<String>,
    tuned: Vec<String>,
    initial: PyReadonlyArray2<'py, f64>,
    kp_range: PyReadonlyArray2<'py, f64>,
    kf_range: PyReadonlyArray2<'py, f64>,
    kg_range: PyReadonlyArray2<'py, f64>,
    lambdas: PyReadonlyArray2<'py, f64>,
    p0: usize,
    t0: f64,
    method: &str,
    horizon: usize,
    starts: Vec<usize>,
    k_l: f64,
    brute_force: bool,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
    rst: Option<RstArgs<'py>>,
    combination: &str,
    exhaustive_limit: usize,
    pairs: bool,
    pair_screen: usize,
    gap_check: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let combination: Combination = combination.parse().map_err(super::to_py_err)?;
    let q = joints("joints_ref", &joints_ref)?;
    let na = axes.len();
    let laws: Option<Vec<RstLaw>> = match &rst {
        None => None,
        Some(v) if v.len() != na => {
            return Err(pyo3::exceptions::PyValueError::new_err("`rst` needs one law per axis"))
        }
        Some(v) => Some(
            v.iter()
                .map(|(r, s, t, p)| {
                    RstLaw::new(r.as_slice()?.to_vec(), s.as_slice()?.to_vec(), t.as_slice()?.to_vec(), *p)
                        .map_err(super::to_py_err)
                })
                .collect::<PyResult<_>>()?,
        ),
    };
    if tuned.len() != na {
        return Err(pyo3::exceptions::PyValueError::new_err("`tuned` needs one entry per axis"));
    }
    let (ids, tunes) = parse_axes(&machine.inner, &axes, &tuned)?;
    let init = rows::<3>("initial", &initial, na)?;
    let kpr = rows::<2>("kp_range", &kp_range, na)?;
    let kfr = rows::<2>("kf_range", &kf_range, na)?;
    let kgr = rows::<2>("kg_range", &kg_range, na)?;
    let lam = rows::<2>("lambdas", &lambdas, na)?;
    let search_axes: Vec<SearchAxis> = (0..na)
        .map(|a| SearchAxis {
            axis: ids[a],
            tuned: tunes[a],
            initial: Gains { kp: init[a][0], kf: init[a][1], kg: init[a][2] },
            kp_range: kpr[a],
            kf_range: kfr[a],
            kg_range: kgr[a],
            lambda_p: lam[a][0],
            lambda_f: lam[a][1],
        })
        .collect();
    let x_ref = axis_columns(&ids, &q);
    let m = machine.inner.clone();
    let r = reference.inner.clone();
    let method = method.to_owned();
    let options = DriveOptions { friction, saturate_current, gravity };
    let mode = if brute_force { Mode::BruteForce } else { Mode::Separable };
    let mode = Decide { mode, combination, exhaustive_limit, pairs, pair_screen, gap_check };
    let out = py.allow_threads(move || {
        guard(move || {
            if q.is_empty() {
                return Err(OgaError::input("joints_ref", "empty trajectory"));
            }
            if r.n_samples() != q.len() {
                return Err(OgaError::input(
                    "reference",
                    format!("has {} samples, the setpoints {}", r.n_samples(), q.len()),
                ));
            }
            let objective = ContourObjective::new(&m.kinematics, &r, q[0]);
            let grid = Grid { p0, t0 };
            if let Some(laws) = laws {
                let loops: Vec<RstLoop> = search_axes
                    .iter()
                    .zip(laws)
                    .map(|(a, law)| Ok(RstLoop { drive: AxisDrive::new(&m, a.axis, te, options)?, law }))
                    .collect::<crate::Result<_>>()?;
                return match method.parse::<Method>()? {
                    Method::A => {
                        oga_a_loops(&m, &loops, &x_ref, &q, &search_axes, grid, &starts, k_l, &objective, mode)
                    }
                    Method::B => oga_b_loops(&m, &loops, &x_ref, &q, &search_axes, grid, horizon, &objective, mode),
                };
            }
            match method.parse::<Method>()? {
                Method::A => oga_a(&m, te, &x_ref, &q, &search_axes, grid, &starts, k_l, &objective, options, mode),
                Method::B => oga_b(&m, te, &x_ref, &q, &search_axes, grid, horizon, &objective, options, mode),
            }
        })
    })?;
    let d = schedule_dict(py, out.kp, out.kf, out.kg, out.x)?;
    d.set_item("simulated_candidates", out.simulated_candidates)?;
    d.set_item("evaluated_combinations", out.evaluated_combinations)?;
    d.set_item("infeasible_hold_instants", out.infeasible_hold_instants)?;
    d.set_item("decisions", out.decisions)?;
    d.set_item("total_cost", out.total_cost)?;
    d.set_item("exhaustive_decisions", out.exhaustive_decisions)?;
    d.set_item("descent_decisions", out.descent_decisions)?;
    d.set_item("descent_sweeps", out.descent_sweeps)?;
    // (sample, hold, chosen, exhaustive) per gap-checked decision.
    d.set_item("gap", out.gap.iter().map(|g| (g.sample, g.hold, g.chosen, g.exhaustive)).collect::<Vec<_>>())?;
    Ok(d)
}

/// Best fixed gains on the (ΔK^P, ΔK^F) grid (Ch.3 §1.3).
#[pyfunction]
#[pyo3(signature = (machine, reference, te, joints_ref, axes, kp_range, kf_range, reference_gains, dkp=0.1, dkf=0.01, coarse_kp=5, coarse_kf=10, exhaustive_limit=crate::best_fixed::FIXED_EXHAUSTIVE_LIMIT, coarse_limit=crate::best_fixed::FIXED_COARSE_LIMIT, starts=crate::best_fixed::FIXED_STARTS, friction=true, saturate_current=true, gravity=true))]
#[allow(clippy::too_many_arguments)]
fn search_best_fixed<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    reference: &PyContourReference,
    te: f64,
    joints_ref: PyReadonlyArray2<'py, f64>,
    axes: Vec<String>,
    kp_range: PyReadonlyArray2<'py, f64>,
    kf_range: PyReadonlyArray2<'py, f64>,
    reference_gains: PyReadonlyArray2<'py, f64>,
    dkp: f64,
    dkf: f64,
    coarse_kp: usize,
    coarse_kf: usize,
    exhaustive_limit: u64,
    coarse_limit: u64,
    starts: usize,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let q = joints("joints_ref", &joints_ref)?;
    let na = axes.len();
    let (ids, _) = parse_axes(&machine.inner, &axes, &[])?;
    let kpr = rows::<2>("kp_range", &kp_range, na)?;
    let kfr = rows::<2>("kf_range", &kf_range, na)?;
    let refg = rows::<2>("reference_gains", &reference_gains, na)?;
    let grid_axes: Vec<FixedGridAxis> = (0..na)
        .map(|a| FixedGridAxis {
            axis: ids[a],
            kp_range: kpr[a],
            kf_range: kfr[a],
            reference: (refg[a][0], refg[a][1]),
        })
        .collect();
    let x_ref = axis_columns(&ids, &q);
    let m = machine.inner.clone();
    let r = reference.inner.clone();
    let cfg = FixedGridConfig {
        dkp,
        dkf,
        coarse_kp: coarse_kp.max(1),
        coarse_kf: coarse_kf.max(1),
        exhaustive_limit,
        coarse_limit,
        starts,
    };
    let options = DriveOptions { friction, saturate_current, gravity };
    let out = py.allow_threads(move || {
        guard(move || {
            if q.is_empty() || r.n_samples() != q.len() {
                return Err(OgaError::input(
                    "reference",
                    format!("has {} samples, the setpoints {}", r.n_samples(), q.len()),
                ));
            }
            let objective = ContourObjective::new(&m.kinematics, &r, q[0]);
            best_fixed(&m, te, &x_ref, &q, &grid_axes, cfg, &objective, options)
        })
    })?;
    let d = PyDict::new(py);
    d.set_item("kp", out.kp)?;
    d.set_item("kf", out.kf)?;
    d.set_item("metric", out.metric)?;
    d.set_item("method", out.method)?;
    d.set_item("grid_sizes", out.grid_sizes)?;
    d.set_item("admissible_sizes", out.admissible_sizes)?;
    d.set_item("simulations", out.simulations)?;
    d.set_item("evaluations", out.evaluations)?;
    d.set_item("sweeps", out.sweeps)?;
    Ok(d)
}

/// Whole-trajectory knot-schedule optimisation (rust/src/optimise/).
#[pyfunction]
#[pyo3(signature = (machine, reference, te, joints_ref, s, axes, tuned, warm, kp_range, kf_range, kg_range, knots=100, placement="time", transition=6, reversal_knots=8, reversal_spacing=3, step=0.1, min_step=1e-4, max_evaluations=200_000, refine=0, refine_fraction=1.0, min_gap=2, stages=3, level_step=0.5, early_min_step=3e-3, stage_step=0.5, expand=1.0, screen=1e-6, rule="per_sample", neighbourhood=2, objective="mean_abs", smooth=0.0, friction=true, saturate_current=true, gravity=true))]
#[allow(clippy::too_many_arguments)]
fn search_optimise<'py>(
    py: Python<'py>,
    machine: &PyMachine,
    reference: &PyContourReference,
    te: f64,
    joints_ref: PyReadonlyArray2<'py, f64>,
    s: Vec<f64>,
    axes: Vec<String>,
    tuned: Vec<String>,
    warm: Vec<PyReadonlyArray2<'py, f64>>,
    kp_range: PyReadonlyArray2<'py, f64>,
    kf_range: PyReadonlyArray2<'py, f64>,
    kg_range: PyReadonlyArray2<'py, f64>,
    knots: usize,
    placement: &str,
    transition: usize,
    reversal_knots: usize,
    reversal_spacing: usize,
    step: f64,
    min_step: f64,
    max_evaluations: usize,
    refine: usize,
    refine_fraction: f64,
    min_gap: usize,
    stages: usize,
    level_step: f64,
    early_min_step: f64,
    stage_step: f64,
    expand: f64,
    screen: f64,
    rule: &str,
    neighbourhood: usize,
    objective: &str,
    smooth: f64,
    friction: bool,
    saturate_current: bool,
    gravity: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let q = joints("joints_ref", &joints_ref)?;
    let n = q.len();
    let na = axes.len();
    if tuned.len() != na || warm.len() != na {
        return Err(pyo3::exceptions::PyValueError::new_err("`tuned` and `warm` need one entry per axis"));
    }
    let (ids, tunes) = parse_axes(&machine.inner, &axes, &tuned)?;
    let kpr = rows::<2>("kp_range", &kp_range, na)?;
    let kfr = rows::<2>("kf_range", &kf_range, na)?;
    let kgr = rows::<2>("kg_range", &kg_range, na)?;
    let warm_g: Vec<Vec<Gains>> = warm
        .iter()
        .map(|w| {
            rows::<3>("warm", w, n).map(|r| r.into_iter().map(|g| Gains { kp: g[0], kf: g[1], kg: g[2] }).collect())
        })
        .collect::<PyResult<_>>()?;
    let search_axes: Vec<SearchAxis> = (0..na)
        .map(|a| SearchAxis {
            axis: ids[a],
            tuned: tunes[a],
            initial: warm_g[a][0],
            kp_range: kpr[a],
            kf_range: kfr[a],
            kg_range: kgr[a],
            lambda_p: 0.0,
            lambda_f: 0.0,
        })
        .collect();
    let placement: Placement = placement.parse().map_err(super::to_py_err)?;
    let rule = Rule::from_name(rule, neighbourhood).map_err(super::to_py_err)?;
    let term: Term = objective.parse().map_err(super::to_py_err)?;
    let x_ref = axis_columns(&ids, &q);
    let m = machine.inner.clone();
    let r = reference.inner.clone();
    let options = DriveOptions { friction, saturate_current, gravity };
    let cfg = OptimiseConfig {
        knots,
        placement,
        transition,
        reversal_knots,
        reversal_spacing,
        step,
        min_step,
        max_evaluations,
        refine,
        refine_fraction,
        min_gap,
        stages,
        level_step,
        early_min_step,
        stage_step,
        expand,
        screen,
        rule,
        term,
        smooth,
    };
    let out = py.allow_threads(move || {
        guard(move || {
            if r.n_samples() != n {
                return Err(OgaError::input(
                    "reference",
                    format!("has {} samples, the setpoints {}", r.n_samples(), n),
                ));
            }
            let objective = ContourObjective::new(&m.kinematics, &r, q[0]);
            optimise(&m, te, &x_ref, &q, &s, &search_axes, &warm_g, cfg, &objective, options)
        })
    })?;
    let d = schedule_dict(py, out.kp, out.kf, out.kg, out.x)?;
    d.set_item("knot_stages", out.gains.iter().map(|g| g.stage).collect::<Vec<_>>())?;
    d.set_item("knot_axes", out.gains.iter().map(|g| g.axis).collect::<Vec<_>>())?;
    d.set_item("knot_which", out.gains.iter().map(|g| g.which).collect::<Vec<_>>())?;
    d.set_item("knot_samples", out.gains.iter().map(|g| g.samples.clone()).collect::<Vec<_>>())?;
    d.set_item("knot_values", out.gains.iter().map(|g| g.values.clone()).collect::<Vec<_>>())?;
    d.set_item("initial_metric", out.initial_metric)?;
    d.set_item("metric", out.metric)?;
    d.set_item("evaluations", out.evaluations)?;
    d.set_item("iterations", out.iterations)?;
    d.set_item("accepted", out.accepted)?;
    d.set_item("inadmissible", out.inadmissible)?;
    d.set_item("violated", out.violated.to_vec())?;
    d.set_item("levels", out.levels)?;
    d.set_item("screen_undone", out.screen_undone)?;
    d.set_item("history", out.history)?;
    let mem = PyDict::new(py);
    let ms = &out.memory;
    mem.set_item("rejoined", ms.rejoined)?;
    mem.set_item("to_end", ms.to_end)?;
    mem.set_item("min", ms.min)?;
    mem.set_item("median", ms.median)?;
    mem.set_item("p95", ms.p95)?;
    mem.set_item("max", ms.max)?;
    mem.set_item("mean", ms.mean)?;
    mem.set_item("mean_window", ms.mean_window)?;
    d.set_item("memory", mem)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The core's defaults and choices, so that Python states none of its own.
    m.add("EXHAUSTIVE_LIMIT", crate::oga::EXHAUSTIVE_LIMIT)?;
    m.add("COMBINATIONS", Combination::NAMES)?;
    m.add("FIXED_EXHAUSTIVE_LIMIT", crate::best_fixed::FIXED_EXHAUSTIVE_LIMIT)?;
    m.add("FIXED_COARSE_LIMIT", crate::best_fixed::FIXED_COARSE_LIMIT)?;
    m.add("FIXED_STARTS", crate::best_fixed::FIXED_STARTS)?;
    m.add("PAIR_SCREEN_TOP", crate::oga::PAIR_SCREEN_TOP)?;
    m.add_function(wrap_pyfunction!(search_optimise, m)?)?;
    m.add_function(wrap_pyfunction!(search_oga, m)?)?;
    m.add_function(wrap_pyfunction!(search_best_fixed, m)?)?;
    Ok(())
}
