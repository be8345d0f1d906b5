//! Planning a whole program: the rotary branch and winding of every block
//! chosen at once, rotary-only moves, flips, and a tolerance gate that says
//! where the plan leaves the programmed path.
//!
//! # Steps
//! 1. **Joints per block.** CL programs: the IKT candidates of every block
//!    ([`kinematics::rotary_candidates`]) and the shortest path over them
//!    ([`crate::rotary_path`]): no flip where one branch covers the path.
//!    Joint programs (`programmed` joints given): the programmed A and C, with
//!    their winding, after a check that they give the block's tool axis and
//!    lie in the ranges (an error naming the block otherwise).
//! 2. **Flips.** A move the shortest path can only make by swinging the table
//!    from one A sign branch to the other (its joint-linear tool axis leaves
//!    the great circle of the programmed axes by more than the axis tolerance)
//!    is, on a cutting move, a [`OgaError::Plan`] naming the block, the A the
//!    path needs, the A range and the ways out; with [`Flips::Retract`] the
//!    planner stops at the block before, retracts along the tool axis by the
//!    machine's clearance, turns the table to the other branch (same tool
//!    axis), comes back and cuts on. Flips in rapids are planned as they are
//!    (non-cutting).
//! 3. **Pieces.** The program is cut into pieces with C_L motion (each planned
//!    by [`feedrate::plan`] on the block joints of step 1) and moves without
//!    C_L motion (rotary-only, e.g. `G0 A0 C0`, and the reorientation of a
//!    retract): these are planned in joint space, joint-linear in A and C at
//!    the fixed C_L, rest to rest, by a minimum-jerk law
//!    λ = 10τ³ − 15τ⁴ + 6τ⁵ whose duration is the shortest multiple of T_e
//!    that the (2.30) differences verify.
//! 4. **Gate.** Every sample's C_L and tool axis (FKT of the setpoint) is
//!    compared with the programmed path at its foot point on the block
//!    chords: the C_L distance to the chord, and the angle to the slerp of the
//!    programmed axes (CL programs) or to the joint-linear axis (joint
//!    programs). On cutting samples (motion "feed") the deviation must stay
//!    within `path_tolerance` mm and `axis_tolerance_deg`, else
//!    [`OgaError::Plan`] names the worst block; the report gives the worst
//!    cutting and non-cutting deviations with their blocks.
//!
//! Every sample carries its [`Motion`] ([`Setpoints::motion`]): that of the
//! block it moves to, or `Retract` for the moves of a retract. Rapids run at
//! the machine's rapid rates and feeds as programmed: each piece is planned
//! by [`feedrate::plan`] with its blocks' feeds and motions.

use std::str::FromStr;

use crate::errors::{OgaError, Result};
use crate::feedrate::{self, Motion, PlanOptions, PlanReport, Setpoints, MM_S_PER_M_MIN};
use crate::kinematics::{self, RotaryCandidate};
use crate::machine::Machine;
use crate::rotary_path::{angle, slerp, RotaryProblem};

/// What the planner does where the programmed orientations cannot be reached
/// on one A sign branch across a cutting move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flips {
    /// Refuse the plan ([`OgaError::Plan`] naming the block), the default.
    Error,
    /// Exact stop, retract along the tool axis, reorient clear, re-approach.
    Retract,
}

impl Flips {
    pub fn as_str(&self) -> &'static str {
        match self {
            Flips::Error => "error",
            Flips::Retract => "retract",
        }
    }
}

impl FromStr for Flips {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Flips> {
        match s {
            "error" => Ok(Flips::Error),
            "retract" => Ok(Flips::Retract),
            other => Err(OgaError::input("flips", format!("{other:?} (expected \"error\" or \"retract\")"))),
        }
    }
}

/// Options of [`plan_program`].
#[derive(Debug, Clone)]
pub struct ProgramOptions {
    pub plan: PlanOptions,
    pub flips: Flips,
    /// Retract distance along the tool axis, mm (the machine file's
    /// `kinematics.retract_clearance`).
    pub clearance: f64,
    /// Gate on cutting samples: C_L distance from the block chords, mm.
    pub path_tolerance: f64,
    /// Gate on cutting samples: tool-axis angle from the programmed
    /// interpolation, degrees; also the flip criterion.
    pub axis_tolerance_deg: f64,
}

impl ProgramOptions {
    pub fn new(machine: &Machine, feed_m_min: f64) -> Self {
        ProgramOptions {
            plan: PlanOptions::new(machine, feed_m_min),
            flips: Flips::Error,
            clearance: machine.kinematics.retract_clearance,
            path_tolerance: DEFAULT_PATH_TOLERANCE,
            axis_tolerance_deg: DEFAULT_AXIS_TOLERANCE_DEG,
        }
    }
}

/// Default C_L gate, mm: the spline's chord tolerance plus rounding.
pub const DEFAULT_PATH_TOLERANCE: f64 = 0.01;
/// Default tool-axis gate, degrees.
pub const DEFAULT_AXIS_TOLERANCE_DEG: f64 = 0.5;
/// A move is a flip when its joint-linear axis leaves the programmed great
/// circle by more than the gate and at least this, degrees.
pub use crate::rotary_path::FLIP_MIN_DEG;

/// The largest deviation of a class of samples and where it is.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Deviation {
    /// C_L distance from the block chord, mm, and its toolpath row.
    pub cl: f64,
    pub cl_row: Option<usize>,
    /// Tool-axis angle from the programmed interpolation, degrees, and row.
    pub axis: f64,
    pub axis_row: Option<usize>,
}

impl Deviation {
    fn add(&mut self, row: usize, cl: f64, axis: f64) {
        if cl > self.cl || self.cl_row.is_none() {
            self.cl = self.cl.max(cl);
            if cl >= self.cl {
                self.cl_row = Some(row);
            }
        }
        if axis > self.axis || self.axis_row.is_none() {
            self.axis = self.axis.max(axis);
            if axis >= self.axis {
                self.axis_row = Some(row);
            }
        }
    }
}

/// The plan of a program: setpoints (with the motion of every sample), report.
#[derive(Debug, Clone)]
pub struct ProgramPlan {
    pub setpoints: Setpoints,
    pub report: PlanReport,
    pub cutting: Deviation,
    pub non_cutting: Deviation,
    /// Retracts planned for flips ([`Flips::Retract`]).
    pub retracts: usize,
    /// Moves without C_L motion planned in joint space (rotary-only moves and
    /// the reorientations of retracts).
    pub rotary_moves: usize,
}

/// Distance below which two C_L are the same point, mm (as `feedrate::Path`).
const SAME_POINT: f64 = 1e-9;

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn cl_of(row: &[f64; 6]) -> [f64; 3] {
    [row[0], row[1], row[2]]
}

/// Block joints of a CL program (shortest path over the candidates).
fn choose_joints(machine: &Machine, axes: &[[f64; 3]], tol: f64) -> Result<crate::rotary_path::RotaryPath> {
    let kin = &machine.kinematics;
    let candidates: Vec<Vec<RotaryCandidate>> = axes.iter().map(|u| kinematics::rotary_candidates(kin, *u)).collect();
    // The rest pose before block 0: A = 0 with the C of the first tilted
    // block's A >= 0 solution, so that a start on the pole is continuous.
    let c0 = candidates.iter().flat_map(|c| c.iter()).find(|c| !c.free_c).map_or(0.0, |c| {
        if c.a >= 0.0 {
            c.c
        } else {
            c.c + 180.0
        }
    });
    let c0 = if c0 > 180.0 { c0 - 360.0 } else { c0 };
    RotaryProblem {
        axes,
        candidates: &candidates,
        c_range: kin.c_range,
        start: (0.0, c0),
        flip_tolerance: tol,
        axis_of: kin.kind.tool_axis_fn(),
    }
    .solve()
}

/// The IKT pose of axis `u` inside the A and C ranges nearest to `near`
/// (|ΔA| + |ΔC|, every winding the C range allows), if any.
fn nearest_pose(machine: &Machine, u: [f64; 3], near: [f64; 2]) -> Option<[f64; 2]> {
    let kin = &machine.kinematics;
    let slack = kinematics::RANGE_SLACK_DEG;
    let cost = |q: &[f64; 2]| (q[0] - near[0]).abs() + (q[1] - near[1]).abs();
    let mut best: Option<[f64; 2]> = None;
    for cand in kinematics::rotary_candidates(kin, u) {
        let windings: Vec<f64> = match kin.c_range {
            _ if cand.free_c => vec![near[1]],
            None => vec![cand.c + 360.0 * ((near[1] - cand.c) / 360.0).round()],
            Some([lo, hi]) => {
                let first = cand.c + 360.0 * ((lo - slack - cand.c) / 360.0).ceil();
                (0..).map(|n| first + 360.0 * n as f64).take_while(|&c| c <= hi + slack).collect()
            }
        };
        for c in windings {
            let q = [cand.a, c];
            if best.map_or(true, |b| cost(&q) < cost(&b)) {
                best = Some(q);
            }
        }
    }
    best
}

/// Checks programmed joints against the tool axes and the ranges.
fn check_programmed(machine: &Machine, axes: &[[f64; 3]], joints: &[[f64; 2]], tol: f64) -> Result<()> {
    let kin = &machine.kinematics;
    let axis_of_rotary = kin.kind.tool_axis_fn();
    for (r, (u, q)) in axes.iter().zip(joints).enumerate() {
        if !(q[0].is_finite() && q[1].is_finite()) {
            return Err(OgaError::input_at(
                "toolpath",
                r,
                format!("programmed {t}, C = ({}, {}) not finite", q[0], q[1], t = kin.kind.tilt_name()),
            ));
        }
        match kin.outside_ranges(q[0], q[1]) {
            Some(out) if out.tilt => {
                return Err(OgaError::Plan {
                    sample: r,
                    message: format!(
                        "programmed {t} = {:.6}° is outside the {t} range [{}, {}]°",
                        q[0],
                        kin.a_range[0],
                        kin.a_range[1],
                        t = kin.kind.tilt_name()
                    ),
                });
            }
            Some(_) => {
                let [lo, hi] = kin.c_range.expect("only a C range can be left");
                return Err(OgaError::Plan {
                    sample: r,
                    message: format!("programmed C = {:.6}° is outside the C range [{lo}, {hi}]°", q[1]),
                });
            }
            None => {}
        }
        let th = angle(axis_of_rotary(q[0], q[1]), *u);
        if th > tol {
            return Err(OgaError::Plan {
                sample: r,
                message: format!(
                    "programmed {t} = {:.6}°, C = {:.6}° give a tool axis {:.6}° from the block's (i, j, k) = ({:.9}, {:.9}, {:.9})",
                    q[0],
                    q[1],
                    th.to_degrees(),
                    u[0],
                    u[1],
                    u[2],
                    t = kin.kind.tilt_name()
                ),
            });
        }
    }
    Ok(())
}

/// The message of an unavoidable flip on the move to block `k`.
fn flip_message(
    machine: &Machine,
    axes: &[[f64; 3]],
    joints: &[(f64, f64)],
    k: usize,
    deviation_deg: f64,
    clearance: f64,
) -> String {
    let kin = &machine.kinematics;
    let (a_prev, c_prev) = joints[k - 1];
    let t = kin.kind.tilt_name();
    // Where the branch of the blocks before the flip runs out of the range:
    // continue it (the IKT solution nearest to the previous one, ranges
    // ignored) until its A leaves the range.
    let mut p = (a_prev, c_prev);
    let need = (k..axes.len()).find_map(|j| {
        let [i, jj, kk] = axes[j];
        let r = (i * i + jj * jj).sqrt();
        let (a1, c1) = (r.atan2(kk).to_degrees(), kin.kind.principal_c(i, jj));
        let near = |c: f64| c + 360.0 * ((p.1 - c) / 360.0).round();
        let x = (a1, near(c1));
        let y = (-a1, near(c1 + 180.0));
        let cost = |q: (f64, f64)| (q.0 - p.0).abs() + (q.1 - p.1).abs();
        p = if cost(x) <= cost(y) { x } else { y };
        let out_c = kin.c_range.is_some_and(|[lo, hi]| p.1 < lo || p.1 > hi);
        let out = p.0 < kin.a_range[0] || p.0 > kin.a_range[1] || out_c;
        out.then_some((j, p.0, p.1))
    });
    let need = match need {
        Some((j, a, c)) => format!(
            "from row {j} on, the tool axes need {t} = {a:.3}°, C = {c:.3}° on the branch of the blocks before ({t} = {a_prev:.3}°, C = {c_prev:.3}°), outside {}",
            kin.ranges_text("or")
        ),
        None => format!(
            "the tool axes cannot stay on the branch of the blocks before ({t} = {a_prev:.3}°, C = {c_prev:.3}°) inside {}",
            kin.ranges_text("and")
        ),
    };
    let (a1, c1) = joints[k];
    format!(
        "orientation flip on a cutting move: {need}; the other branch ({t} = {a1:.3}°, C = {c1:.3}° here) swings the table across this move and the tool axis leaves the programmed one by {deviation_deg:.2}°. \
         Ways out: plan with flips=\"retract\" (job file: [plan] flips = \"retract\"; oga plan --flips retract; exact stop, retract {clearance} mm along the tool axis, reorient clear of the part, re-approach), \
         change the program's tool axes (lead/tilt) so that one {t} sign branch covers the cut, or fixture the part turned so that its orientations fall inside the {t} range"
    )
}

/// A piece of the program.
enum Piece {
    /// Blocks with C_L motion: toolpath rows, their joints, feeds, motions;
    /// `fixed`: the programmed pose the gate compares with instead of the
    /// piece's own chords (the moves of a retract).
    Path {
        rows: Vec<usize>,
        cl_u: Vec<[f64; 6]>,
        joints: Vec<[f64; 2]>,
        feed: Vec<f64>,
        motion: Vec<Motion>,
        fixed: Option<[f64; 6]>,
    },
    /// A joint-space move at a fixed C_L; the gate compares with the
    /// programmed C_L `programmed_cl`.
    Rotary { row: usize, cl: [f64; 3], programmed_cl: [f64; 3], from: [f64; 2], to: [f64; 2], motion: Motion },
}

/// Rest-to-rest joint move at fixed C_L, joint-linear in A and C with the
/// minimum-jerk law (module doc, step 3). Returns the samples after the
/// start pose with their λ, the last one at `to`.
fn rotary_move(
    machine: &Machine,
    cl: [f64; 3],
    from: [f64; 2],
    to: [f64; 2],
    opts: &PlanOptions,
) -> Result<Vec<([f64; 5], f64)>> {
    let kin = &machine.kinematics;
    let pose = |l: f64| {
        let a = from[0] + l * (to[0] - from[0]);
        let c = from[1] + l * (to[1] - from[1]);
        let p = kinematics::linear_axes(kin, cl, a, c);
        [p[0], p[1], p[2], a, c]
    };
    let q0 = pose(0.0);
    if (to[0] - from[0]).abs() < 1e-12 && (to[1] - from[1]).abs() < 1e-12 {
        return Ok(Vec::new());
    }
    // No C_L feed to hold: the move runs as fast as the axes may traverse,
    // each at most at its rapid rate (<= V^max; V^max when the machine file
    // gives none).
    let lim: Vec<_> = crate::machine::AxisId::ALL
        .iter()
        .map(|&id| {
            let a = machine.axis(id);
            (a.rapid_internal().min(a.v_max_internal()), a.a_max_internal(), a.j_max_internal())
        })
        .collect();
    // Derivative bounds of q(λ) by differences on 64 cells.
    let m = 64;
    let qs: Vec<[f64; 5]> = (0..=m).map(|n| pose(n as f64 / m as f64)).collect();
    let h = 1.0 / m as f64;
    let mut d1 = [0.0f64; 5];
    let mut d2 = [0.0f64; 5];
    for n in 0..m {
        for a in 0..5 {
            d1[a] = d1[a].max(((qs[n + 1][a] - qs[n][a]) / h).abs());
            if n + 1 < m {
                d2[a] = d2[a].max(((qs[n + 2][a] - 2.0 * qs[n + 1][a] + qs[n][a]) / (h * h)).abs());
            }
        }
    }
    // Minimum-jerk peaks: λ' 1.875/T, λ'' 5.774/T², λ''' 60/T³.
    let mut t_min: f64 = opts.te * 3.0;
    for a in 0..5 {
        let (v, acc, j) = (lim[a].0 * opts.margin, lim[a].1 * opts.margin, lim[a].2 * opts.margin);
        t_min = t_min.max(1.875 * d1[a] / v);
        t_min = t_min.max((5.774 * d1[a] / acc + 3.516 * d2[a] / acc).sqrt());
        t_min = t_min.max((60.0 * d1[a] / j + 32.5 * d2[a] / j).cbrt());
    }
    let mut n = (t_min / opts.te).ceil().max(3.0) as usize;
    for _ in 0..200 {
        let out: Vec<([f64; 5], f64)> = (1..=n)
            .map(|k| {
                let tau = k as f64 / n as f64;
                let l = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                (pose(l), l)
            })
            .collect();
        let mut all = Vec::with_capacity(n + 1);
        all.push(q0);
        all.extend(out.iter().map(|x| x.0));
        let u = feedrate::utilisation(&all, opts.te, true);
        let ok = (0..5).all(|a| {
            u[a].v <= lim[a].0 * (1.0 + 1e-9) && u[a].a <= lim[a].1 * (1.0 + 1e-9) && u[a].j <= lim[a].2 * (1.0 + 1e-9)
        });
        if ok {
            return Ok(out);
        }
        n = ((n as f64) * 1.05).ceil() as usize + 1;
    }
    Err(OgaError::input("toolpath", "internal: a rotary-only move could not be verified within the axis limits"))
}

/// Plans a program (see the module doc). `rows`: [x, y, z, i, j, k] per
/// block; `feed` per block (NaN: programmed); `motion` per block (the move
/// to it); `programmed`: joint programs' A, C per block (degrees).
pub fn plan_program(
    machine: &Machine,
    rows: &[[f64; 6]],
    feed: &[f64],
    motion: &[Motion],
    programmed: Option<&[[f64; 2]]>,
    opts: &ProgramOptions,
) -> Result<ProgramPlan> {
    let n = rows.len();
    if feed.len() != n || motion.len() != n || programmed.is_some_and(|p| p.len() != n) {
        return Err(OgaError::input("toolpath", "feed, motion and joints need one value per block"));
    }
    if n < 2 {
        return Err(OgaError::input("toolpath", format!("needs at least 2 blocks, got {n}")));
    }
    if !(opts.clearance.is_finite() && opts.clearance > 0.0) {
        return Err(OgaError::input("clearance", format!("must be > 0 mm, got {}", opts.clearance)));
    }
    if !(opts.path_tolerance.is_finite() && opts.path_tolerance > 0.0) {
        return Err(OgaError::input("path_tolerance", format!("must be > 0 mm, got {}", opts.path_tolerance)));
    }
    if !(opts.axis_tolerance_deg.is_finite() && opts.axis_tolerance_deg > 0.0) {
        return Err(OgaError::input("axis_tolerance_deg", format!("must be > 0 deg, got {}", opts.axis_tolerance_deg)));
    }
    let mut axes = Vec::with_capacity(n);
    for (r, row) in rows.iter().enumerate() {
        if let Some(c) = row[..3].iter().position(|v| !v.is_finite()) {
            return Err(OgaError::input_at(
                "toolpath",
                r,
                format!("C_L coordinate {} is {}", ["x", "y", "z"][c], row[c]),
            ));
        }
        axes.push(kinematics::unit_axis([row[3], row[4], row[5]], "toolpath", r)?);
    }
    let tol = opts.axis_tolerance_deg.to_radians();
    let axis_of_rotary = machine.kinematics.kind.tool_axis_fn();
    // 1. joints per block.
    let (joints, flips): (Vec<[f64; 2]>, Vec<crate::rotary_path::Flip>) = match programmed {
        Some(p) => {
            check_programmed(machine, &axes, p, tol)?;
            (p.to_vec(), Vec::new())
        }
        None => {
            let rp = choose_joints(machine, &axes, tol.max(FLIP_MIN_DEG.to_radians()))?;
            (rp.joints.iter().map(|&(a, c)| [a, c]).collect(), rp.flips)
        }
    };
    // 2. flips on cutting moves.
    let mut retract_at = vec![false; n];
    for f in &flips {
        if motion[f.block].is_cutting() {
            match opts.flips {
                Flips::Error => {
                    let jt: Vec<(f64, f64)> = joints.iter().map(|j| (j[0], j[1])).collect();
                    return Err(OgaError::Plan {
                        sample: f.block,
                        message: flip_message(machine, &axes, &jt, f.block, f.deviation_deg, opts.clearance),
                    });
                }
                Flips::Retract => retract_at[f.block] = true,
            }
        }
    }
    // 3. pieces.
    let mut pieces: Vec<Piece> = Vec::new();
    let new_path = |r: usize, j: [f64; 2]| Piece::Path {
        rows: vec![r],
        cl_u: vec![rows[r]],
        joints: vec![j],
        feed: vec![feed[r]],
        motion: vec![motion[r]],
        fixed: None,
    };
    pieces.push(new_path(0, joints[0]));
    let mut retracts = 0;
    for r in 1..n {
        let (cl0, cl1) = (cl_of(&rows[r - 1]), cl_of(&rows[r]));
        let still = dist(cl0, cl1) <= SAME_POINT;
        if retract_at[r] {
            // Turn the table at a block whose axis both branches reach: block
            // r − 1 (onto the branch of block r), else block r (reached on
            // the branch of block r − 1); stop there, retract along its axis,
            // turn, come back and cut on.
            retracts += 1;
            let flip_tol = tol.max(FLIP_MIN_DEG.to_radians());
            let ordinary = |k: usize, from: [f64; 2], to: [f64; 2]| {
                crate::rotary_path::joint_linear_deviation(
                    axis_of_rotary,
                    axes[k - 1],
                    axes[k],
                    (from[0], from[1]),
                    (to[0], to[1]),
                ) <= flip_tol
            };
            let other = |k: usize, branch_of: [f64; 2]| {
                nearest_pose(machine, axes[k], branch_of)
                    .filter(|q| (q[0] - joints[k][0]).abs() + (q[1] - joints[k][1]).abs() > 1e-9)
            };
            let turn_at = match other(r - 1, joints[r]) {
                Some(q) if ordinary(r, q, joints[r]) => Some((r - 1, joints[r - 1], q)),
                _ => match other(r, joints[r - 1]) {
                    Some(q) if ordinary(r, joints[r - 1], q) => Some((r, q, joints[r])),
                    _ => None,
                },
            };
            let Some((k, old, new)) = turn_at else {
                return Err(OgaError::Plan {
                    sample: r,
                    message: format!(
                        "orientation flip on a cutting move that cannot be retracted here: neither the tool axis of the block before ({t} = {:.3}°, C = {:.3}°) nor this block's ({t} = {:.3}°, C = {:.3}°) has a pose on the other branch inside the ranges that continues the cut without a swing",
                        joints[r - 1][0], joints[r - 1][1], joints[r][0], joints[r][1], t = machine.kinematics.kind.tilt_name()
                    ),
                });
            };
            if k == r {
                // Cut on to block r on the branch before.
                if let Some(Piece::Path { rows: pr, cl_u, joints: pj, feed: pf, motion: pm, .. }) = pieces.last_mut() {
                    pr.push(r);
                    cl_u.push(rows[r]);
                    pj.push(old);
                    pf.push(feed[r]);
                    pm.push(motion[r]);
                }
            }
            let u = axes[k];
            let at = cl_of(&rows[k]);
            let up = [at[0] + opts.clearance * u[0], at[1] + opts.clearance * u[1], at[2] + opts.clearance * u[2]];
            let up_row = [up[0], up[1], up[2], u[0], u[1], u[2]];
            pieces.push(Piece::Path {
                rows: vec![k, k],
                cl_u: vec![rows[k], up_row],
                joints: vec![old, old],
                feed: vec![f64::NAN, f64::NAN],
                motion: vec![Motion::Retract, Motion::Retract],
                fixed: Some(rows[k]),
            });
            pieces.push(Piece::Rotary {
                row: k,
                cl: up,
                programmed_cl: at,
                from: old,
                to: new,
                motion: Motion::Retract,
            });
            pieces.push(Piece::Path {
                rows: vec![k, k],
                cl_u: vec![up_row, rows[k]],
                joints: vec![new, new],
                feed: vec![f64::NAN, f64::NAN],
                motion: vec![Motion::Retract, Motion::Retract],
                fixed: Some(rows[k]),
            });
            let mut p = new_path(k, new);
            if k + 1 == r {
                if let Piece::Path { rows: pr, cl_u, joints: pj, feed: pf, motion: pm, .. } = &mut p {
                    pr.push(r);
                    cl_u.push(rows[r]);
                    pj.push(joints[r]);
                    pf.push(feed[r]);
                    pm.push(motion[r]);
                }
            }
            pieces.push(p);
            continue;
        }
        let turn = (joints[r][0] - joints[r - 1][0]).abs() > 1e-12 || (joints[r][1] - joints[r - 1][1]).abs() > 1e-12;
        if still && turn {
            pieces.push(Piece::Rotary {
                row: r,
                cl: cl1,
                programmed_cl: cl1,
                from: joints[r - 1],
                to: joints[r],
                motion: motion[r],
            });
            pieces.push(new_path(r, joints[r]));
            continue;
        }
        if let Some(Piece::Path { rows: pr, cl_u, joints: pj, feed: pf, motion: pm, .. }) = pieces.last_mut() {
            if still {
                continue; // repeated block
            }
            pr.push(r);
            cl_u.push(rows[r]);
            pj.push(joints[r]);
            pf.push(feed[r]);
            pm.push(motion[r]);
        }
    }
    // Plan the pieces and join them (one dwell sample at each joint, as at
    // the exact stops inside a plan).
    let te = opts.plan.te;
    let mut out = Setpoints::default();
    let mut mo: Vec<Motion> = Vec::new();
    let mut reports: Vec<PlanReport> = Vec::new();
    let mut rotary_moves = 0;
    let mut cutting = Deviation::default();
    let mut non_cutting = Deviation::default();
    let joint_program = programmed.is_some();
    for piece in &pieces {
        match piece {
            Piece::Path { rows: pr, cl_u, joints: pj, feed: pf, motion: pm, fixed } => {
                if pr.len() < 2 {
                    continue;
                }
                let mut po = opts.plan.clone();
                po.block_joints = Some(pj.clone());
                po.follow_joints = joint_program;
                let (sp, rep) = feedrate::plan(machine, cl_u, pf, pm, &po).map_err(|e| remap_rows(e, pr))?;
                let s0 = out.s.last().copied().unwrap_or(0.0);
                if !out.q.is_empty() {
                    out.s.push(s0);
                    out.q.push(*out.q.last().unwrap());
                    mo.push(*mo.last().unwrap());
                    out.row.push(*out.row.last().unwrap());
                }
                // Gate: each sample against its block's chord.
                let nseg = cl_u.len() - 1;
                for (k, q) in sp.q.iter().enumerate() {
                    let p = kinematics::fkt_one(&machine.kinematics, q);
                    let cl = [p[0], p[1], p[2]];
                    let u = [p[3], p[4], p[5]];
                    // The chord of the block move the planner put the sample
                    // on (a foot-point search can run ahead on paths that go
                    // back and forth along one line, as drilling cycles do).
                    let seg = sp.row[k].clamp(1, nseg) - 1;
                    let (lam, mut d) = on_chord(cl_u, cl, seg);
                    let reference = if let Some(f) = fixed {
                        d = dist(cl, cl_of(f));
                        [f[3], f[4], f[5]]
                    } else if joint_program {
                        let (a, b) = (pj[seg], pj[seg + 1]);
                        axis_of_rotary(a[0] + lam * (b[0] - a[0]), a[1] + lam * (b[1] - a[1]))
                    } else {
                        let ua = [cl_u[seg][3], cl_u[seg][4], cl_u[seg][5]];
                        let ub = [cl_u[seg + 1][3], cl_u[seg + 1][4], cl_u[seg + 1][5]];
                        slerp(unit(ua), unit(ub), lam)
                    };
                    let dev = angle(u, reference).to_degrees();
                    // The motion of the block move the sample is on, as the
                    // planner attributes it (rest samples at a vertex to the
                    // move that ends there: the rest after a cut is cutting,
                    // the rest after a rapid is not); the gate classes the
                    // sample by it, so the gate and the cutting mask agree.
                    let m = sp.motion[k];
                    // The rest samples at the ends belong to the blocks there.
                    let row = pr[seg + 1];
                    if m.is_cutting() {
                        cutting.add(row, d, dev);
                    } else {
                        non_cutting.add(row, d, dev);
                    }
                    mo.push(m);
                    out.row.push(row);
                }
                out.s.extend(sp.s.iter().map(|s| s + s0));
                out.q.extend_from_slice(&sp.q);
                reports.push(rep);
            }
            Piece::Rotary { row, cl, programmed_cl, from, to, motion: m } => {
                let start = match out.q.last() {
                    Some(q) => *q,
                    None => {
                        let p = kinematics::linear_axes(&machine.kinematics, *cl, from[0], from[1]);
                        out.s.push(0.0);
                        out.q.push([p[0], p[1], p[2], from[0], from[1]]);
                        mo.push(*m);
                        out.row.push(*row);
                        out.q[0]
                    }
                };
                let from = [start[3], start[4]];
                let samples = rotary_move(machine, *cl, from, *to, &opts.plan).map_err(|e| remap_rows(e, &[*row]))?;
                if samples.is_empty() {
                    continue;
                }
                rotary_moves += 1;
                let s0 = *out.s.last().unwrap();
                out.s.push(s0);
                out.q.push(start);
                mo.push(*m);
                out.row.push(*row);
                // The programmed reorientation: the slerp between the two tool
                // axes (CL programs) or joint-linear (joint programs).
                let (u0, u1) = (axis_of_rotary(from[0], from[1]), axis_of_rotary(to[0], to[1]));
                for (q, l) in samples {
                    let p = kinematics::fkt_one(&machine.kinematics, &q);
                    let d = dist([p[0], p[1], p[2]], *programmed_cl);
                    let dev =
                        if joint_program { 0.0 } else { angle([p[3], p[4], p[5]], slerp(u0, u1, l)).to_degrees() };
                    if m.is_cutting() {
                        cutting.add(*row, d, dev);
                    } else {
                        non_cutting.add(*row, d, dev);
                    }
                    out.s.push(s0);
                    out.q.push(q);
                    mo.push(*m);
                    out.row.push(*row);
                }
            }
        }
    }
    if cutting.cl > opts.path_tolerance || cutting.axis > opts.axis_tolerance_deg {
        let (row, what) = if cutting.axis / opts.axis_tolerance_deg >= cutting.cl / opts.path_tolerance {
            (
                cutting.axis_row.unwrap_or(0),
                format!(
                    "the tool axis leaves the programmed one by {:.4}° (tolerance {}°)",
                    cutting.axis, opts.axis_tolerance_deg
                ),
            )
        } else {
            (
                cutting.cl_row.unwrap_or(0),
                format!("C_L leaves the block chord by {:.6} mm (tolerance {} mm)", cutting.cl, opts.path_tolerance),
            )
        };
        return Err(OgaError::Plan {
            sample: row,
            message: format!(
                "the plan leaves the programmed path on a cutting move: {what}, worst on the move to this block. \
                 The gates are the plan options path_tolerance (mm) and axis_gate_deg (job file: [plan]; oga plan --axis-gate-deg); \
                 interpolation=\"linear\" follows the blocks' chords and great circles exactly"
            ),
        });
    }
    let nq = out.q.len();
    out.t = (0..nq).map(|k| k as f64 * te).collect();
    out.feed = (0..nq).map(|k| if k == 0 { 0.0 } else { (out.s[k] - out.s[k - 1]) / te / MM_S_PER_M_MIN }).collect();
    out.motion = mo;
    let report = merge_reports(&reports, &out, opts, rotary_moves)?;
    Ok(ProgramPlan { setpoints: out, report, cutting, non_cutting, retracts, rotary_moves })
}

fn unit(u: [f64; 3]) -> [f64; 3] {
    let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    [u[0] / n, u[1] / n, u[2] / n]
}

/// Foot point of `p` on the chord `seg` of `cl_u`: (λ ∈ [0, 1], distance).
fn on_chord(cl_u: &[[f64; 6]], p: [f64; 3], seg: usize) -> (f64, f64) {
    let a = cl_of(&cl_u[seg]);
    let b = cl_of(&cl_u[seg + 1]);
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let lam = if dd > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1] + (p[2] - a[2]) * d[2]) / dd).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = [a[0] + lam * d[0], a[1] + lam * d[1], a[2] + lam * d[2]];
    (lam, dist(p, x))
}

/// Row index of a piece's error mapped back to the toolpath.
fn remap_rows(e: OgaError, rows: &[usize]) -> OgaError {
    let map = |k: usize| rows.get(k).copied().unwrap_or(k);
    match e {
        OgaError::Input { name, sample: Some(k), message } => OgaError::Input { name, sample: Some(map(k)), message },
        OgaError::Unreachable { sample, message } => OgaError::Unreachable { sample: map(sample), message },
        OgaError::Plan { sample, message } => OgaError::Plan { sample: map(sample), message },
        other => other,
    }
}

/// One report for the joined pieces.
fn merge_reports(
    reports: &[PlanReport],
    sp: &Setpoints,
    opts: &ProgramOptions,
    rotary_moves: usize,
) -> Result<PlanReport> {
    let first =
        reports.first().ok_or_else(|| OgaError::input("toolpath", "zero-length path: every block has the same C_L"))?;
    let te = opts.plan.te;
    let mut r = first.clone();
    let n = sp.q.len();
    r.n_samples = n;
    r.cycle_time = (n.max(1) - 1) as f64 * te;
    r.lower_bound_time = reports.iter().map(|x| x.lower_bound_time).sum();
    r.filter_time = reports.iter().map(|x| x.filter_time).fold(0.0, f64::max);
    r.iterations = reports.iter().map(|x| x.iterations).max().unwrap_or(0);
    r.path_length = reports.iter().map(|x| x.path_length).sum();
    r.stops = reports.iter().map(|x| x.stops).sum::<usize>() + reports.len() - 1 + rotary_moves;
    r.max_deviation = reports.iter().map(|x| x.max_deviation).fold(0.0, f64::max);
    r.max_axis_deviation = reports.iter().map(|x| x.max_axis_deviation).fold(0.0, f64::max);
    r.linear_segments = reports.iter().map(|x| x.linear_segments).sum();
    r.corners = reports.iter().map(|x| x.corners).sum();
    r.sections = reports.iter().map(|x| x.sections).sum::<usize>() + rotary_moves;
    r.lp_sections = reports.iter().map(|x| x.lp_sections).sum();
    r.utilisation = feedrate::utilisation(&sp.q, te, true);
    for a in 0..5 {
        let (u, l) = (r.utilisation[a], r.limits[a]);
        if u.v > l.v * (1.0 + 1e-9) || u.a > l.a * (1.0 + 1e-9) || u.j > l.j * (1.0 + 1e-9) {
            return Err(OgaError::input(
                "toolpath",
                format!("internal: joined pieces exceed the limits of axis {}", crate::machine::AxisId::ALL[a].name()),
            ));
        }
    }
    Ok(r)
}
