//! Feedrate planning: the time parametrisation s(t) of a G1 tool path under
//! F_prog and the axis V^max, A^max, J^max limits (thesis §1.2.4, §1.4, (1.11),
//! (1.27), (2.30), Table 2.2), sampled at T_e.
//!
//! # Method
//! 1. **Geometry.** [`Interpolation::Spline`] (default): a C² cubic spline
//!    through the block C_L points (chord-length knots) and, with the same
//!    knots, through the block joint angles A, C (IKT of the block axes, C
//!    unwrapped; u = u(A, C)), cut at corners and kept linear where it would
//!    leave a chord by more than the tolerance ([`crate::spline`]): the CNC
//!    way of machining G1 CAM output, whose facets (sagitta up to the CAM
//!    tolerance, 1e-4 mm in App. B) would otherwise show a (2.30) jerk of
//!    ≈ 8·sag/T_e³ at every block. [`Interpolation::Linear`]: C_L linear
//!    between blocks and u by slerp in the workpiece frame (§1.2.4, Fig 1.10).
//!    s is the C_L arc length (1.11) of the interpolated curve. The joint path
//!    q(s) comes from the IKT (`kinematics`) on a uniform s-grid of spacing
//!    h = F_max·T_e/4.
//! 2. **Geometric derivatives at the sampling scale.** q_s, q_ss, q_sss are the
//!    central differences of q with a stencil of Δ = 4h = F_max·T_e, i.e. exactly
//!    the differences (2.30) would see on samples taken at the programmed feed;
//!    their magnitudes are maximised over ±Δ (any sampling phase). At a G1
//!    corner this is the corner as the T_e sampler sees it, not a Dirac.
//! 3. **Pointwise bound (1.27)** with split budgets: ṡ ≤ min(F_prog, V/|q_s|,
//!    √(α·A/|q_ss|), ∛(β·J/|q_sss|)) per axis (α = [`ALPHA`], β = [`BETA`]). The
//!    rest of each axis's A and J budgets goes to the tangential acceleration s̈
//!    and jerk s⃛ (axis accel = q_s s̈ + q_ss ṡ², axis jerk = q_s s⃛ + 3 q_ss ṡ s̈ +
//!    q_sss ṡ³), which gives a pointwise tangential acceleration bound a_t(s).
//! 4. **Jerk-limited profile: V/A look-ahead + FIR.** A forward/backward pass in
//!    b = ṡ² (exact for piecewise-constant s̈) gives the time-optimal V/A profile
//!    s₁(t) under the caps and a_t; s₁ is sampled at T_e and filtered by a moving
//!    average of m samples (T_f = m·T_e), the FIR jerk-limitation used by CNC
//!    interpolators ("acceleration/deceleration after interpolation", Tajima &
//!    Sencer). Filtering the *scalar* s keeps every sample on the path, and the
//!    filtered differences are averages of s₁'s: |ṡ| and |s̈| stay within
//!    the window's bounds and |s⃛| ≤ 2·a_t/T_f, which the a_t of step 3 budgets.
//!    Because the filter mixes a window of T_f, caps and a_t are first eroded
//!    over the distance that window can cover: F_max·(T_f + 3T_e) on a G1
//!    polyline, the local speed bound (cap + a·T) × (T_f + 3T_e) on the
//!    spline. T_f is chosen among [`FILTER_TIMES`] (in parallel) for the
//!    shortest cycle time. On the spline a second family of candidates
//!    smooths in arc length instead: the moving average of b = ṡ² over a
//!    window L ([`SPACE_WINDOWS`]) keeps |b'| ≤ 2a_t and bounds
//!    |s⃛| = ṡ|b''|/2 ≤ 2a_t·ṡ/L (the window in time adapts to the speed; its
//!    erosion is L/2, not F·T_f), followed by a short time FIR
//!    ([`SPACE_FIR_TIMES`]) that rounds the start and stop, where b'' is
//!    unbounded. Those candidates stop as soon as they need more samples than
//!    the best time FIR.
//! 5. **Jerk-limited LP** (with [`PlanOptions::jerk_lp`], default): a
//!    further candidate per section, the time-optimal jerk-limited profile by
//!    sequential linear programming in b = ṡ² ([`jerk_lp`]) on the
//!    section's own LP grid (at most [`LP_POINTS`] points), with q_sss from
//!    the stencil the (2.30) jerk difference sees at the speed bound; the
//!    profile is sampled directly (plus a FIR over about two LP cells when a
//!    cell lasts longer than T_e). Its repair lowers, where samples exceed a
//!    limit, that kind of limit in the LP (velocity bound, A or J), since a
//!    lower speed bound alone does not cure a jerk excess. Of all verified
//!    candidates the one with the fewest samples is kept. The LP is tried
//!    only where the fastest FIR candidate takes more than
//!    (1 + [`LP_MIN_GAIN`]) times the section's V/A-only time (below
//!    which no plan goes), and given up as soon as its rounds are projected
//!    ([`jerk_lp::projected_time`]) to end where it can no longer take
//!    fewer samples than the best FIR candidate. Sections of more
//!    than [`LP_MAX_GRID`] grid points are planned by the LP alone (FIRs
//!    only if it fails), on a grid of [`LP_LONG_STRIDE`] planner cells, in
//!    overlapping windows of [`LP_WINDOW`] points
//!    ([`jerk_lp::solve_windowed`]): every window plans to a stop at its end
//!    and keeps all but its last [`LP_OVERLAP`] points, the next one starts
//!    from the kept speeds; a repair re-solves from the first window it
//!    touches.
//!    5b. **Feeds and rapids.** Each block keeps its feed (the grid's feed bound
//!    is per segment, minimum of both at a vertex, blocks beyond the
//!    section's stops left out); a rapid's feed is its
//!    rapid path speed (the per-axis rapid rates over its joint chord);
//!    a change between feed and rapid is an exact stop. Grid spacing and
//!    erosion use the section's own top feed.
//! 6. **Verification by (2.30).** The joint setpoints (IKT of the sampled
//!    C_L, u) are differenced exactly as (2.30), with the machine at rest before
//!    the first and after the last sample. Any sample over a limit (V, A, J of any
//!    axis, or the tool-tip feed) lowers the caps (by (1/r)^(1/p), p = 1, 2, 3)
//!    and a_t locally and the plan is redone, until no sample violates anything.
//!    Planning uses `margin`·limits (0.98); verification uses the limits.
//!
//! The lower bound on the cycle time is the time-optimal V/A-only profile
//! (bidirectional integration of the exact constraint −A ≤ q_s s̈ + q_ss ṡ² ≤ A,
//! ṡ ≤ min(F, V/|q_s|), Bobrow 1985) on the same grid and derivatives.
//!
//! Units inside: mm, deg, s (axis limits through `Axis::*_internal`); feeds at
//! the API in m/min.
//!
//! # Layout
//! Step 1 in `geometry`, steps 2–3 and the lower bound in `bounds`, step 4 in
//! `fir`, step 5 in `lp_section` (with the sequential LP [`jerk_lp`] and
//! its interior-point solver [`banded_ipm`]), step 6 in
//! `verify`; the sections, stops and the choice among candidates ([`plan`])
//! here.

pub mod banded_ipm;
mod bounds;
mod fir;
mod geometry;
pub mod jerk_lp;
mod lp_section;
mod verify;

use bounds::{lower_bound, Grid};
use fir::{plan_section, Candidate, Filter};
use geometry::start_pose;
pub use geometry::Path;
use lp_section::plan_section_lp;
use verify::limits;
pub use verify::utilisation;

use std::str::FromStr;

use rayon::prelude::*;

use crate::errors::{OgaError, Result};
use crate::kinematics;
use crate::machine::Machine;
use crate::spline::SplineOptions;

/// Geometric interpolation between blocks.
#[derive(Debug, Clone, Copy)]
pub enum Interpolation {
    /// C_L linear, u by slerp (§1.2.4, Fig 1.10): the G1 polyline itself.
    Linear,
    /// C² cubic spline through the block points ([`crate::spline`]).
    Spline(SplineOptions),
}

impl Interpolation {
    pub fn as_str(&self) -> &'static str {
        match self {
            Interpolation::Linear => "linear",
            Interpolation::Spline(_) => "spline",
        }
    }
}

/// Kind of a block's move (the toolpath's `motion` column) and of each
/// sample ([`Setpoints::motion`]). Anything but `Feed` is non-cutting:
/// contour errors and the searches leave it out. The codes (`as u8`) are
/// those of the Python binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Motion {
    /// Cutting move at the block's programmed feed.
    #[default]
    Feed = 0,
    /// Rapid traverse (G0, APT RAPID): at the machine's rapid rates
    /// ([`crate::machine::Axis::rapid_internal`]), whatever its feed.
    Rapid = 1,
    /// The moves of a retract around a flip (`crate::program`): along the
    /// tool axis and back at the default feed, and the reorientation clear
    /// of the part.
    Retract = 2,
}

impl Motion {
    pub fn as_str(&self) -> &'static str {
        match self {
            Motion::Feed => "feed",
            Motion::Rapid => "rapid",
            Motion::Retract => "retract",
        }
    }
    pub fn is_cutting(&self) -> bool {
        *self == Motion::Feed
    }
    /// The motion of a program block from its code (`Motion as u8`, the
    /// array form the bindings pass): a block is programmed as a feed or a
    /// rapid; retracts are the planner's own.
    pub fn of_block(code: u8, block: usize) -> Result<Motion> {
        match code {
            0 => Ok(Motion::Feed),
            1 => Ok(Motion::Rapid),
            other => Err(OgaError::input("motion", format!("block {block}: code {other} (0 feed, 1 rapid)"))),
        }
    }
}

impl FromStr for Motion {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Motion> {
        match s {
            "feed" => Ok(Motion::Feed),
            "rapid" => Ok(Motion::Rapid),
            "retract" => Ok(Motion::Retract),
            other => Err(OgaError::input("motion", format!("{other:?} (expected \"feed\", \"rapid\" or \"retract\")"))),
        }
    }
}

/// "spline" (with the default [`SplineOptions`]) or "linear".
impl FromStr for Interpolation {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Interpolation> {
        match s {
            "spline" => Ok(Interpolation::Spline(SplineOptions::default())),
            "linear" => Ok(Interpolation::Linear),
            _ => Err(OgaError::UnknownOption {
                name: "interpolation",
                expected: "\"spline\" or \"linear\"",
                got: s.to_owned(),
            }),
        }
    }
}

/// Which candidates plan a section: `Auto` the FIR candidates and the
/// jerk-limited LP (step 5, [`PlanOptions::jerk_lp`]), `Fir` the FIR
/// candidates only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanMethod {
    Auto,
    Fir,
}

impl PlanMethod {
    pub fn as_str(self) -> &'static str {
        match self {
            PlanMethod::Auto => "auto",
            PlanMethod::Fir => "fir",
        }
    }
    /// The value of [`PlanOptions::jerk_lp`] for this method.
    pub fn jerk_lp(self) -> bool {
        self == PlanMethod::Auto
    }
}

impl FromStr for PlanMethod {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<PlanMethod> {
        match s {
            "auto" => Ok(PlanMethod::Auto),
            "fir" => Ok(PlanMethod::Fir),
            _ => Err(OgaError::UnknownOption { name: "method", expected: "\"auto\" or \"fir\"", got: s.to_owned() }),
        }
    }
}

/// mm/s per m/min.
pub const MM_S_PER_M_MIN: f64 = 1000.0 / 60.0;
/// Share of each axis's A^max given to the path-curvature term q_ss ṡ².
pub const ALPHA: f64 = 0.7;
/// Share of each axis's J^max given to the q_sss ṡ³ term.
pub const BETA: f64 = 0.6;
/// Candidate FIR lengths T_f, s.
pub const FILTER_TIMES: [f64; 9] = [0.024, 0.048, 0.072, 0.096, 0.12, 0.15, 0.2, 0.26, 0.36];
/// Candidate arc-length windows L of the b = ṡ² moving average, mm.
pub const SPACE_WINDOWS: [f64; 7] = [1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0];
/// Candidate end-rounding FIR lengths with [`SPACE_WINDOWS`], s.
pub const SPACE_FIR_TIMES: [f64; 3] = [0.024, 0.06, 0.12];

/// Largest section grid planned by one LP among the FIR candidates; longer
/// sections are planned by the windowed LP alone (the FIR candidates only if
/// it fails): the interior-point cost grows linearly (banded normal
/// equations, [`banded_ipm`]), ~20 µs per LP point per round.
pub const LP_MAX_GRID: usize = 40_000;

/// A section's jerk-limited LP is tried only when the fastest FIR candidate
/// takes more than (1 + this) times the section's V/A-only time, the least
/// any plan can take.
pub const LP_MIN_GAIN: f64 = 0.02;

/// Repair rounds of the LP candidate at most (it is one candidate among
/// several: a section it cannot verify quickly keeps the FIR plans).
pub const LP_MAX_REPAIRS: usize = 20;

/// Points of the LP's own grid per section, at most (see
/// [`plan_section_lp`]).
pub const LP_POINTS: usize = 3000;

/// LP grid of sections longer than [`LP_POINTS`] planner cells: this many
/// planner cells per LP cell (about ṡT_e/2 at the section's top feed).
pub const LP_LONG_STRIDE: usize = 2;

/// Free points per window of the windowed LP ([`jerk_lp::solve_windowed`]);
/// at least [`LP_POINTS`], so that sections up to [`LP_MAX_GRID`] stay one LP.
pub const LP_WINDOW: usize = LP_POINTS;

/// Look-ahead points of each window beyond what it keeps.
pub const LP_OVERLAP: usize = 500;

/// Refuse plans longer than this many samples (a repair loop gone wrong).
pub const MAX_SAMPLES: usize = 50_000_000;

/// Options of [`plan`].
#[derive(Debug, Clone)]
pub struct PlanOptions {
    /// Programmed feed F_prog, m/min, for blocks without their own feed.
    pub feed: f64,
    /// Sampling period T_e, s.
    pub te: f64,
    /// Planning uses margin·(V, A, J); verification uses the full limits.
    pub margin: f64,
    /// Verification/repair rounds before giving up.
    pub max_iterations: usize,
    /// Candidate FIR lengths, s (empty: [`FILTER_TIMES`]).
    pub filter_times: Vec<f64>,
    /// Geometric interpolation between blocks (default: spline).
    pub interpolation: Interpolation,
    /// Also plan each section by the jerk-limited LP ([`jerk_lp`]) and
    /// keep it when it is faster (sections up to [`LP_MAX_GRID`] grid points).
    pub jerk_lp: bool,
    /// (A, C) of every block in degrees, chosen by the caller (the whole-path
    /// branch and winding of `crate::program`, or a joint program's own);
    /// None: the IKT chain nearest to the previous block.
    pub block_joints: Option<Vec<[f64; 2]>>,
    /// With `block_joints`: the joint path takes A and C from the program
    /// (the joint spline, or joint-linear blocks in linear mode: exact at the
    /// blocks also on the A = 0 pole) instead of the IKT of its tool axis.
    pub follow_joints: bool,
}

impl PlanOptions {
    pub fn new(machine: &Machine, feed_m_min: f64) -> Self {
        PlanOptions {
            feed: feed_m_min,
            te: machine.machine.te,
            margin: 0.98,
            max_iterations: 80,
            filter_times: Vec::new(),
            interpolation: Interpolation::Spline(SplineOptions::default()),
            jerk_lp: true,
            block_joints: None,
            follow_joints: false,
        }
    }
}

/// Sampled setpoints: sample k at t = k·T_e.
#[derive(Debug, Clone, Default)]
pub struct Setpoints {
    pub t: Vec<f64>,
    /// Arc length along C_L, mm.
    pub s: Vec<f64>,
    /// [X, Y, Z, A, C], mm and deg.
    pub q: Vec<[f64; 5]>,
    /// Tool-tip speed along C_L, (s_k − s_{k−1})/T_e, m/min (0 at k = 0).
    pub feed: Vec<f64>,
    /// Motion of the block move each sample lies on.
    pub motion: Vec<Motion>,
    /// Row (index into the planned `rows`) of the block that move goes to;
    /// a sample on a vertex belongs to the move that ends there.
    pub row: Vec<usize>,
}

/// Peak |v|, |a|, |j| of one axis by (2.30), axis units (mm or deg) per s^n.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisUse {
    pub v: f64,
    pub a: f64,
    pub j: f64,
}

#[derive(Debug, Clone)]
pub struct PlanReport {
    pub n_samples: usize,
    pub te: f64,
    /// (n_samples − 1)·T_e, s.
    pub cycle_time: f64,
    /// Time-optimal V/A-only time on the same path, s.
    pub lower_bound_time: f64,
    /// FIR length chosen, s.
    pub filter_time: f64,
    /// Verification rounds of the chosen plan (1 = verified at once).
    pub iterations: usize,
    pub path_length: f64,
    /// Number of exact stops at sharp corners.
    pub stops: usize,
    /// Per axis X..C, by (2.30) on the returned setpoints.
    pub utilisation: [AxisUse; 5],
    /// Per axis X..C: V^max, A^max, J^max in axis units per s^n.
    pub limits: [AxisUse; 5],
    /// "linear" or "spline".
    pub interpolation: &'static str,
    /// Max distance of the interpolated C_L from the block chords, mm (0 for linear).
    pub max_deviation: f64,
    /// Max angle of the interpolated tool axis from the blocks' linear
    /// interpolation, deg (0 for linear).
    pub max_axis_deviation: f64,
    /// Spline mode: block moves kept linear (spline over the tolerance), and
    /// corner points where the spline is cut.
    pub linear_segments: usize,
    pub corners: usize,
    /// Rest-to-rest sections, and how many of them the jerk-limited LP
    /// planned (the others: the fastest FIR candidate).
    pub sections: usize,
    pub lp_sections: usize,
}

/// A vertex where the (2.30)-sampled kink only passes below
/// [`STOP_FRACTION`]·F is an exact stop: a sharp corner.
pub const STOP_FRACTION: f64 = 0.25;

/// Arc lengths of the exact stops (sharp corners) of the path. At an isolated
/// kink of the joint path, Δq_s per axis, a sample pair straddling it changes
/// the axis velocity by ṡ·|Δq_s| within one T_e, so passing needs
/// ṡ·|Δq_s| ≤ J·T_e² and ≤ A·T_e. When that speed is below STOP_FRACTION·F and
/// the neighbouring blocks are long compared with the distance covered at it
/// in 0.25 s (so stopping is cheaper than crawling), the vertex is a stop.
fn stop_points(machine: &Machine, path: &Path, opts: &PlanOptions) -> Vec<f64> {
    let lim = limits(machine);
    let kin = &machine.kinematics;
    let te = opts.te;
    let mut out = Vec::new();
    for v in 1..path.cl.len() - 1 {
        if path.motion[v - 1] != path.motion[v] {
            out.push(path.cum[v]); // rapid to feed or back: exact stop
            continue;
        }
        if !path.is_break(v) {
            continue; // C² inside a spline run: no kink
        }
        let sc = path.cum[v];
        let (lp, ln) = (path.cum[v] - path.cum[v - 1], path.cum[v + 1] - path.cum[v]);
        let eps = 1e-4 * lp.min(ln).min(1.0);
        let at = |seg: usize, s: f64, prev: (f64, f64)| match path.programmed_joints(machine, seg, s) {
            Ok(Some(q)) => Some(q),
            Ok(None) => kinematics::ikt_one(kin, &path.eval(seg, s), prev.0, prev.1, 0).ok(),
            Err(_) => None,
        };
        let Some(qc) = at(v - 1, sc, (0.0, 0.0)) else { continue };
        let p = (qc[3], qc[4]);
        let (Some(qm), Some(qn)) = (at(v - 1, sc - eps, p), at(v, sc + eps, p)) else { continue };
        let mut vpass = f64::INFINITY;
        for a in 0..5 {
            let dq = ((qn[a] - qc[a]) - (qc[a] - qm[a])).abs() / eps;
            if dq > 1e-12 {
                vpass = vpass.min(opts.margin * (lim[a].j * te * te).min(lim[a].a * te) / dq);
            }
        }
        let f = path.feed[v - 1].min(path.feed[v]);
        if vpass < STOP_FRACTION * f && vpass * 0.25 < lp.min(ln) {
            out.push(sc);
        }
    }
    out
}

/// Plans the setpoints of a G1 tool path (see the module doc).
/// `rows`: [x, y, z, i, j, k] per block; `feed`: per-block feed in m/min
/// (NaN = `opts.feed`).
pub fn plan(
    machine: &Machine,
    rows: &[[f64; 6]],
    feed: &[f64],
    motion: &[Motion],
    opts: &PlanOptions,
) -> Result<(Setpoints, PlanReport)> {
    if !(opts.te.is_finite() && opts.te > 0.0) {
        return Err(OgaError::input("te", format!("must be > 0 s, got {}", opts.te)));
    }
    if !(opts.margin > 0.0 && opts.margin <= 1.0) {
        return Err(OgaError::input("margin", format!("must lie in (0, 1], got {}", opts.margin)));
    }
    if opts.block_joints.as_ref().is_some_and(|j| j.len() != rows.len()) {
        return Err(OgaError::input("block_joints", "needs one (A, C) per block"));
    }
    // Block joints outside the ranges cannot be followed: the IKT of the
    // samples (which keeps the ranges) would jump to another pose, a joint
    // step no feed makes feasible (the section loop would slow down without
    // end). Refused here, naming the block.
    if let Some(j) = &opts.block_joints {
        let kin = &machine.kinematics;
        if let Some(r) = j.iter().position(|q| kin.outside_ranges(q[0], q[1]).is_some()) {
            return Err(OgaError::Plan {
                sample: r,
                message: format!(
                    "block joints {t} = {:.6}°, C = {:.6}° lie outside {}",
                    j[r][0],
                    j[r][1],
                    kin.ranges_text("or"),
                    t = kin.kind.tilt_name()
                ),
            });
        }
    }
    let path = Path::new(
        machine,
        rows,
        feed,
        motion,
        opts.feed,
        opts.interpolation,
        opts.block_joints.as_deref(),
        opts.follow_joints,
    )?;
    let lim = limits(machine);
    let tfs: Vec<f64> = if opts.filter_times.is_empty() { FILTER_TIMES.to_vec() } else { opts.filter_times.clone() };
    let mut filters: Vec<Filter> = tfs.iter().map(|&t| Filter::Time(t)).collect();
    let n_time = filters.len();
    if opts.filter_times.is_empty() && matches!(opts.interpolation, Interpolation::Spline(_)) {
        for &l in &SPACE_WINDOWS {
            for &t in &SPACE_FIR_TIMES {
                filters.push(Filter::Space(l, t));
            }
        }
    }
    // Sections between exact stops; their grids chain the IKT branch.
    let mut bounds = vec![0.0];
    bounds.extend(stop_points(machine, &path, opts));
    bounds.push(path.length());
    let mut grids = Vec::with_capacity(bounds.len() - 1);
    let mut prev = match &opts.block_joints {
        Some(j) => (j[path.row[0]][0], j[path.row[0]][1]),
        None => start_pose(&machine.kinematics, &path.u),
    };
    for w in bounds.windows(2) {
        let g = Grid::new(machine, &path, w[0], w[1], prev, opts.te, opts.margin)?;
        prev = (g.last[3], g.last[4]);
        grids.push(g);
    }
    let lbs: Vec<f64> = grids.iter().map(|g| lower_bound(g, &lim)).collect();
    let lb: f64 = lbs.iter().sum();
    let best: Vec<Candidate> = grids
        .par_iter()
        .zip(&lbs)
        .map(|(g, &lb_g)| {
            // Long sections: the windowed LP alone when it verifies (the FIR
            // candidates erode every cap over their window and cost a
            // repair loop each on the whole section).
            if opts.jerk_lp && g.n > LP_MAX_GRID {
                if let Ok(c) = plan_section_lp(machine, &path, g, opts, MAX_SAMPLES, f64::INFINITY) {
                    return Ok(c);
                }
            }
            // Time-FIR candidates first; the arc-length ones may then give up as
            // soon as they need more samples than the best of those (bounded
            // work and memory on paths where they would crawl).
            let first: Vec<Result<Candidate>> =
                filters[..n_time].par_iter().map(|&f| plan_section(machine, &path, g, opts, f, MAX_SAMPLES)).collect();
            let budget = first.iter().filter_map(|r| r.as_ref().ok()).map(|c| c.s.len()).min().unwrap_or(MAX_SAMPLES);
            let mut rest: Vec<Result<Candidate>> =
                filters[n_time..].par_iter().map(|&f| plan_section(machine, &path, g, opts, f, budget)).collect();
            // The LP cannot beat the V/A-only time: where a FIR candidate is
            // already within LP_MIN_GAIN of it (slow straight moves, short
            // rapids), the LP's interior-point rounds would buy nothing.
            let fir_best = first.iter().chain(&rest).filter_map(|r| r.as_ref().ok()).map(|c| c.s.len()).min();
            let lp_may_gain = fir_best.map_or(true, |k| (k - 1) as f64 * opts.te > (1.0 + LP_MIN_GAIN) * lb_g);
            if opts.jerk_lp && g.n <= LP_MAX_GRID && lp_may_gain {
                // A profile of continuous time T takes at least T/T_e + 1
                // samples: from (k − 1)·T_e on it cannot beat k samples.
                let give_up = fir_best.map_or(f64::INFINITY, |k| (k - 1) as f64 * opts.te);
                rest.push(plan_section_lp(machine, &path, g, opts, budget, give_up));
            }
            let mut best: Option<Candidate> = None;
            let mut first_err = None;
            for r in first.into_iter().chain(rest.into_iter().filter(|r| r.is_ok())) {
                match r {
                    Ok(c) => {
                        if best.as_ref().map_or(true, |b| c.s.len() < b.s.len()) {
                            best = Some(c);
                        }
                    }
                    Err(e) => {
                        first_err.get_or_insert(e);
                    }
                }
            }
            best.ok_or_else(|| first_err.expect("at least one candidate"))
        })
        .collect::<Result<Vec<_>>>()?;
    // Concatenate: one extra dwell sample at each stop, so that three samples
    // sit exactly on the corner and no (2.30) window spans it.
    let mut s = Vec::new();
    let mut q = Vec::new();
    let (mut tf_max, mut iterations) = (0.0f64, 0usize);
    let n_sections = best.len();
    let lp_sections = best.iter().filter(|c| c.lp).count();
    for (i, c) in best.into_iter().enumerate() {
        if i > 0 {
            s.push(*s.last().unwrap());
            q.push(*q.last().unwrap());
        }
        tf_max = tf_max.max(c.tf);
        iterations = iterations.max(c.iterations);
        s.extend(c.s);
        q.extend(c.q);
    }
    let te = opts.te;
    let n = s.len();
    let util = utilisation(&q, te, true);
    for a in 0..5 {
        let (u, l) = (util[a], lim[a]);
        if u.v > l.v * (1.0 + 1e-9) || u.a > l.a * (1.0 + 1e-9) || u.j > l.j * (1.0 + 1e-9) {
            return Err(OgaError::input(
                "toolpath",
                format!("internal: joined sections exceed the limits of axis {}", machine.axis_ids()[a].name()),
            ));
        }
    }
    let t: Vec<f64> = (0..n).map(|k| k as f64 * te).collect();
    let feed: Vec<f64> = (0..n).map(|k| if k == 0 { 0.0 } else { (s[k] - s[k - 1]) / te / MM_S_PER_M_MIN }).collect();
    let mut seg = 0;
    let mut row = Vec::with_capacity(n);
    let motion: Vec<Motion> = s
        .iter()
        .map(|&sk| {
            seg = path.seek(seg, sk);
            // A sample on a vertex (to rounding of the arc lengths) belongs
            // to the move that ends there: the rest after a cut is cutting.
            let mut on = seg;
            while on > 0 && sk <= path.cum[on] + 1e-9 * path.cum[on].max(1.0) {
                on -= 1;
            }
            row.push(path.row[on + 1]);
            path.motion[on]
        })
        .collect();
    let report = PlanReport {
        n_samples: n,
        te,
        cycle_time: (n - 1) as f64 * te,
        lower_bound_time: lb,
        filter_time: tf_max,
        iterations,
        path_length: path.length(),
        stops: bounds.len() - 2,
        utilisation: util,
        limits: lim,
        interpolation: opts.interpolation.as_str(),
        max_deviation: path.max_deviation(),
        max_axis_deviation: path.max_axis_deviation(),
        linear_segments: path.spline.as_ref().map_or(path.n_seg(), |s| s.linear_segments),
        corners: path
            .spline
            .as_ref()
            .map_or(path.cl.len().saturating_sub(2), |s| s.breaks.iter().filter(|&&b| b).count().saturating_sub(2)),
        sections: n_sections,
        lp_sections,
    };
    Ok((Setpoints { t, s, q, feed, motion, row }, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_parse_and_name_themselves() {
        // the strings of the Python API, and its error messages
        for s in ["spline", "linear"] {
            assert_eq!(s.parse::<Interpolation>().unwrap().as_str(), s);
        }
        for s in ["auto", "fir"] {
            assert_eq!(s.parse::<PlanMethod>().unwrap().as_str(), s);
        }
        assert!(PlanMethod::Auto.jerk_lp() && !PlanMethod::Fir.jerk_lp());
        let e = "cubic".parse::<Interpolation>().unwrap_err().to_string();
        assert_eq!(e, "`interpolation` must be \"spline\" or \"linear\", got \"cubic\"");
        let e = "lp".parse::<PlanMethod>().unwrap_err().to_string();
        assert_eq!(e, "`method` must be \"auto\" or \"fir\", got \"lp\"");
    }

    fn machine() -> Machine {
        Machine::mikron_ucp710()
    }

    fn check(m: &Machine, sp: &Setpoints, te: f64) {
        let u = utilisation(&sp.q, te, true);
        let l = limits(m);
        for a in 0..5 {
            assert!(u[a].v <= l[a].v * (1.0 + 1e-9), "axis {a} v {} > {}", u[a].v, l[a].v);
            assert!(u[a].a <= l[a].a * (1.0 + 1e-9), "axis {a} a {} > {}", u[a].a, l[a].a);
            assert!(u[a].j <= l[a].j * (1.0 + 1e-9), "axis {a} j {} > {}", u[a].j, l[a].j);
        }
        assert_eq!(sp.s[0], 0.0);
    }

    fn line(len: f64, n: usize) -> Vec<[f64; 6]> {
        (0..n).map(|i| [0.0, len * i as f64 / (n - 1) as f64, 0.0, 0.0, 0.0, 1.0]).collect()
    }

    #[test]
    fn straight_line_respects_limits_and_feed() {
        let m = machine();
        let rows = line(100.0, 2);
        let feed = vec![f64::NAN; rows.len()];
        let opts = PlanOptions::new(&m, 3.0);
        let (sp, rep) = plan(&m, &rows, &feed, &vec![Motion::Feed; rows.len()], &opts).unwrap();
        check(&m, &sp, opts.te);
        assert!((sp.s.last().unwrap() - 100.0).abs() < 1e-9);
        assert!(sp.feed.iter().all(|&f| f <= 3.0 * (1.0 + 1e-9)));
        let ratio = rep.cycle_time / rep.lower_bound_time;
        assert!(ratio < 1.3, "ratio {ratio} ({} vs {})", rep.cycle_time, rep.lower_bound_time);
    }

    #[test]
    fn block_joints_outside_the_c_range_are_refused_naming_the_block() {
        // The pose (A, C) = (3.054°, 100.817°) of u = (sin 3°, −0.01, ·) on
        // the A ≥ 0 branch, with C limited to [−90°, 90°]: the samples' IKT
        // would take the A ≤ 0 pose (C = −79.2°), a 180° C step at the first
        // sample that no feed can make (the sections slowed down without end).
        let mut m = machine();
        m.kinematics.c_range = Some([-90.0, 90.0]);
        let side = 3f64.to_radians().sin();
        let u = [side, -0.01, (1.0 - side * side - 1e-4).sqrt()];
        let rows = vec![[0.0, 0.0, 10.0, u[0], u[1], u[2]], [0.0, 0.0, 0.0, u[0], u[1], u[2]]];
        let q = crate::kinematics::rotary_candidates(&m.kinematics, u);
        let up = q.iter().find(|c| c.a > 0.0).unwrap();
        assert!(up.c > 90.0, "{up:?}");
        let mut opts = PlanOptions::new(&m, 3.0);
        opts.block_joints = Some(vec![[up.a, up.c]; 2]);
        match plan(&m, &rows, &[f64::NAN; 2], &[Motion::Feed; 2], &opts) {
            Err(OgaError::Plan { sample, message }) => {
                assert_eq!(sample, 0);
                assert!(message.contains("C range [-90, 90]"), "{message}");
            }
            other => panic!("{:?}", other.map(|r| r.1.n_samples)),
        }
    }

    #[test]
    fn a_slow_block_beyond_a_stop_does_not_slow_the_rapid_before_it() {
        // A 9 mm rapid down to a peck at 0.15 m/min (2.5 mm/s): the change
        // from rapid to feed is an exact stop, so the rapid is planned at its
        // own rate. It used to take the peck's feed at its last grid point,
        // which the FIR erosion spread over the whole rapid (3.6 s for 9 mm).
        let m = machine();
        let rows =
            vec![[0.0, 0.0, 10.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0, 0.0, 1.0], [0.0, 0.0, -2.0, 0.0, 0.0, 1.0]];
        let feed = [f64::NAN, f64::NAN, 0.15];
        let motion = [Motion::Rapid, Motion::Rapid, Motion::Feed];
        let opts = PlanOptions::new(&m, 3.0);
        let (sp, rep) = plan(&m, &rows, &feed, &motion, &opts).unwrap();
        check(&m, &sp, opts.te);
        assert_eq!(rep.sections, 2);
        let rapid_top = sp.feed.iter().zip(&sp.motion).filter(|(_, &k)| k == Motion::Rapid).map(|(f, _)| *f);
        let peck_top = sp.feed.iter().zip(&sp.motion).filter(|(_, &k)| k == Motion::Feed).map(|(f, _)| *f);
        let (rapid_top, peck_top) = (rapid_top.fold(0.0, f64::max), peck_top.fold(0.0, f64::max));
        assert!(peck_top <= 0.15 * (1.0 + 1e-9), "{peck_top}");
        assert!(rapid_top > 5.0, "rapid at {rapid_top} m/min");
        // the peck itself: 3 mm at 2.5 mm/s, 1.2 s and its start and stop
        let t_rapid = sp.motion.iter().filter(|&&k| k == Motion::Rapid).count() as f64 * opts.te;
        assert!(t_rapid < 0.5, "rapid {t_rapid} s, cycle {} s", rep.cycle_time);
    }

    #[test]
    fn sharp_corner() {
        let m = machine();
        let rows =
            vec![[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 30.0, 0.0, 0.0, 0.0, 1.0], [0.0, 30.0, 30.0, 0.0, 0.0, 1.0]];
        let feed = vec![f64::NAN; 3];
        let opts = PlanOptions::new(&m, 3.0);
        let (sp, _) = plan(&m, &rows, &feed, &vec![Motion::Feed; rows.len()], &opts).unwrap();
        check(&m, &sp, opts.te);
    }

    #[test]
    fn five_axis_path() {
        let m = machine();
        let rows: Vec<[f64; 6]> = (0..400)
            .map(|i| {
                let t = i as f64 / 399.0;
                let a = (-30.0 * t).to_radians();
                let c = (90.0 * t).to_radians();
                [20.0 * t, 40.0 * (t * 3.0).sin(), 5.0 * t, a.sin() * c.sin(), a.sin() * c.cos(), a.cos()]
            })
            .collect();
        let feed = vec![f64::NAN; rows.len()];
        let opts = PlanOptions::new(&m, 3.0);
        let (sp, _) = plan(&m, &rows, &feed, &vec![Motion::Feed; rows.len()], &opts).unwrap();
        check(&m, &sp, opts.te);
        let u = utilisation(&sp.q, opts.te, true);
        assert!(u[3].v > 0.0 && u[4].v > 0.0);
    }

    #[test]
    fn spline_zigzag_corners_and_short_sections() {
        // 2 mm blocks turning by ±5° (spline would leave the tolerance: kept
        // linear) and ±30° (corners, exact stops, 2 mm sections): every limit
        // respected, no crawl in the arc-length candidates.
        let m = machine();
        for ang in [5.0f64, 30.0] {
            let mut rows = vec![[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]];
            for i in 0..40 {
                let th = if i % 2 == 1 { ang / 2.0 } else { -ang / 2.0 }.to_radians();
                let p = *rows.last().unwrap();
                rows.push([0.0, p[1] + 2.0 * th.cos(), p[2] + 2.0 * th.sin(), 0.0, 0.0, 1.0]);
            }
            let feed = vec![f64::NAN; rows.len()];
            let opts = PlanOptions::new(&m, 3.0);
            let (sp, rep) = plan(&m, &rows, &feed, &vec![Motion::Feed; rows.len()], &opts).unwrap();
            check(&m, &sp, opts.te);
            assert!(rep.n_samples < 3000, "{ang}: {}", rep.n_samples);
            assert!(rep.max_deviation < 1e-12);
        }
    }

    #[test]
    fn bad_inputs_name_the_row() {
        let m = machine();
        let opts = PlanOptions::new(&m, 3.0);
        let mut rows = line(10.0, 5);
        rows[2][1] = f64::NAN;
        let e = plan(&m, &rows, &[f64::NAN; 5], &[Motion::Feed; 5], &opts).unwrap_err().to_string();
        assert!(e.contains("sample 2"), "{e}");
        let rows = vec![[1.0, 2.0, 3.0, 0.0, 0.0, 1.0]; 4];
        let e = plan(&m, &rows, &[f64::NAN; 4], &[Motion::Feed; 4], &opts).unwrap_err().to_string();
        assert!(e.contains("zero-length"), "{e}");
        let e = plan(&m, &line(1.0, 2)[..1], &[f64::NAN], &[Motion::Feed], &opts).unwrap_err().to_string();
        assert!(e.contains("at least 2"), "{e}");
    }
}
