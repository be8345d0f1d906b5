//! Step 5 of the plan (module docs of `feedrate`): a section planned by the
//! jerk-limited sequential LP ([`super::jerk_lp`]) on its own LP grid, with
//! the same verification/repair loop as the FIR candidates.

use crate::errors::{OgaError, Result};
use crate::machine::Machine;

use super::bounds::va_bound;
use super::bounds::Grid;
use super::fir::{fir, sample_profile, Candidate};
use super::geometry::Path;
use super::jerk_lp;
use super::verify::{limits, verify};
use super::{PlanOptions, LP_LONG_STRIDE, LP_MAX_GRID, LP_MAX_REPAIRS, LP_OVERLAP, LP_POINTS, LP_WINDOW, MAX_SAMPLES};

/// Plans one section (rest to rest) with the sequential jerk-limited LP
/// ([`super::jerk_lp`]) on the section's grid, sampled at T_e without a
/// filter; the same verification/repair loop as [`super::fir::plan_section`] lowers the
/// bound U locally where a sample violates a limit.
///
/// `give_up` (s): the candidate is abandoned (an error) once a round's
/// projected traversal time ([`jerk_lp::projected_time`], across the
/// repair rounds too) reaches it: the caller passes the time at which the
/// profile could no longer beat the best other candidate (infinite: never).
pub(super) fn plan_section_lp(
    machine: &Machine,
    path: &Path,
    grid: &Grid,
    opts: &PlanOptions,
    max_samples: usize,
    give_up: f64,
) -> Result<Candidate> {
    let te = opts.te;
    let lim = limits(machine);
    let margin = opts.margin;
    let va = va_bound(grid, &lim, margin);
    let moving: Vec<usize> = (0..5).filter(|&a| grid.rs.iter().any(|r| r[a] != 0.0)).collect();
    // The LP's own grid: the planner's (ṡT_e/4 at F) up to LP_POINTS points,
    // coarser beyond. Finer LP grids are ill-conditioned (the jerk rows are
    // second differences over h²: at T_e = 1 ms the interior-point method
    // stalls) and cost more, while the sampled check below repairs whatever
    // the coarse grid misses.
    // Sections over LP_MAX_GRID planner points are planned in overlapping
    // windows ([`jerk_lp::solve_windowed`]) on a grid of LP_LONG_STRIDE
    // planner cells per LP cell.
    let stride = if grid.n <= LP_MAX_GRID {
        ((grid.n - 1) as f64 / LP_POINTS as f64).ceil().max(1.0) as usize
    } else {
        LP_LONG_STRIDE
    };
    let nl = (grid.n - 1).div_ceil(stride) + 1;
    let hl = grid.length / (nl - 1) as f64;
    let derivs = lp_derivatives(machine, path, grid, nl, hl, &moving)?;
    // Where a cell lasts longer than T_e (coarse LP grid, fast sampling) a
    // moving average over about two cells at F turns the steps of s̈ between
    // cells into ramps, so the jerk rows need not assume a step per sample.
    let fir_len = ((2.0 * hl / (grid.fmax * te)).ceil() as usize).max(1);
    let step_time = (fir_len as f64 * te).max(te / 0.75);
    // Fine grid points nearest to coarse point i (within half a coarse
    // cell): bounds move to the coarse grid as their extremes there; what the
    // linear b between coarse points misses, the sampled check repairs.
    let window = |i: usize| -> std::ops::RangeInclusive<usize> {
        let x = i as f64 * hl;
        let lo = ((x - 0.5 * hl) / grid.h).ceil().max(0.0) as usize;
        let hi = (((x + 0.5 * hl) / grid.h).floor() as usize).min(grid.n - 1);
        let (lo, hi) = if i > 0 && i + 1 < nl { (lo.max(1), hi.min(grid.n - 2)) } else { (lo, hi) };
        lo.min(hi)..=hi
    };
    let u0_fine: Vec<f64> = (0..grid.n)
        .map(|i| {
            let mut c = grid.feed[i];
            for (l, &q) in lim.iter().zip(&grid.qs[i]) {
                if q > 0.0 {
                    c = c.min(margin * l.v / q);
                }
            }
            (c * c).min(va[i])
        })
        .collect();
    let u0: Vec<f64> = (0..nl).map(|i| window(i).map(|k| u0_fine[k]).fold(f64::INFINITY, f64::min)).collect();
    let coarse_max =
        |fine: &[f64]| -> Vec<f64> { (0..nl).map(|i| window(i).map(|k| fine[k]).fold(0.0, f64::max)).collect() };
    // Repair spreads over the (2.30) stencil plus a few cells.
    let reach = ((grid.fmax * 3.0 * te) / grid.h).ceil() as usize + 4;
    let mut mult = vec![1.0f64; nl];
    let mut ascale = vec![1.0f64; nl];
    let mut jscale = vec![1.0f64; nl];
    // Each repair round warm-starts from the previous round's bound U, with
    // the small final slack (the profile only changes near the repairs).
    let mut u_start = u0.clone();
    let mut lp_opts = jerk_lp::Options { give_up, ..jerk_lp::Options::default() };
    let mut times = Vec::new();
    let windows = jerk_lp::Windows { size: LP_WINDOW, keep: LP_WINDOW - LP_OVERLAP };
    let mut prev: Option<(Vec<f64>, Vec<f64>)> = None;
    let mut changed = 0usize;
    let mut last_msg = String::new();
    for iteration in 1..=opts.max_iterations.min(LP_MAX_REPAIRS) {
        let upper: Vec<f64> = u0.iter().zip(&mult).map(|(u, m)| u * m * m).collect();
        let axes = moving
            .iter()
            .zip(&derivs)
            .map(|(&a, d)| jerk_lp::AxisPath {
                qs: &d.qs,
                qss: &d.qss,
                qsss: &d.qsss,
                a: margin * lim[a].a,
                j: margin * lim[a].j,
            })
            .collect();
        let problem = jerk_lp::Problem {
            h: hl,
            step_time,
            te,
            span_unit: hl / LP_SUB as f64,
            upper: &upper,
            axes,
            ascale: &ascale,
            jscale: &jscale,
        };
        let reuse = prev.as_ref().map(|(b, u): &(Vec<f64>, Vec<f64>)| (&b[..], &u[..], changed));
        let (b, u_end, _) = jerk_lp::solve_windowed(&problem, &lp_opts, &u_start, windows, reuse)?;
        // The first call's rounds are projected inside the SLP; from there
        // on, each repair is one more round (from its third on).
        let time = jerk_lp::traversal_time(&b, hl);
        times.push(time);
        if jerk_lp::projected_time(&times) >= give_up {
            return Err(OgaError::input(
                "toolpath",
                format!("jerk-limited LP given up at verification round {iteration}: {time:.6} s, projected ≥ {give_up:.6} s"),
            ));
        }
        u_start = u_end.clone();
        lp_opts.slack = lp_opts.slack.min(0.02);
        lp_opts.rounds = 1;
        let v: Vec<f64> = b.iter().map(|x| x.max(0.0).sqrt()).collect();
        let s1 = sample_profile(&v, hl, grid.length, te, max_samples.min(MAX_SAMPLES));
        if s1.len() > max_samples.min(MAX_SAMPLES) {
            return Err(OgaError::input(
                "toolpath",
                format!(
                    "feedrate planning needs more than {} samples for {:.3} mm from s = {:.3} mm: {last_msg}",
                    max_samples.min(MAX_SAMPLES),
                    grid.length,
                    grid.s0
                ),
            ));
        }
        let sl = if fir_len > 1 { fir(&s1, fir_len) } else { s1 };
        let s: Vec<f64> = sl.iter().map(|x| grid.s0 + x).collect();
        let q = path.joints(machine, &s, grid.prev)?;
        let found = verify(grid, &lim, &machine.kinematics.kind.axis_names(), te, &sl, &s, &q, reach);
        if found.worst.0 <= 1.0 {
            return Ok(Candidate { s, q, tf: fir_len as f64 * te, iterations: iteration, lp: true });
        }
        // The LP's limits are lowered where the samples exceed them, by the
        // kind of limit exceeded (a lower speed bound alone does not cure a
        // jerk excess: the LP just meets the new bound with full jerk).
        let shrink = |r: f64| if r > 0.0 { (0.995 / r).clamp(0.3, 0.98) } else { 1.0 };
        let (rv, ra, rj) = (coarse_max(&found.v), coarse_max(&found.a), coarse_max(&found.j));
        changed = nl;
        for i in 0..nl {
            let (fv, fa, fj) = (shrink(rv[i]), shrink(ra[i]), shrink(rj[i]));
            if fv < 1.0 || fa < 1.0 || fj < 1.0 {
                changed = changed.min(i);
            }
            mult[i] *= fv;
            ascale[i] *= fa;
            jscale[i] *= fj;
        }
        prev = Some((b, u_end));
        last_msg = found.worst.1;
    }
    Err(OgaError::input(
        "toolpath",
        format!(
            "jerk-limited LP planning did not meet the axis limits after {} rounds: {last_msg}",
            opts.max_iterations.min(LP_MAX_REPAIRS)
        ),
    ))
}

/// One moving axis's derivatives on the LP grid.
struct LpAxis {
    qs: Vec<f64>,
    qss: Vec<f64>,
    qsss: Vec<[f64; jerk_lp::SPANS]>,
}

/// Sub-points per LP cell: the unit of the q_sss stencils.
const LP_SUB: usize = 4;

/// Signed q_s, q_ss (central differences over ±hl) and q_sss (over ±m·d,
/// ±2m·d, d = hl/[`LP_SUB`], m = 1..=[`jerk_lp::SPANS`]) of the `moving`
/// axes at the `nl` points i·`hl` of a section. The path is extended
/// linearly beyond the ends, where the machine rests anyway.
fn lp_derivatives(
    machine: &Machine,
    path: &Path,
    grid: &Grid,
    nl: usize,
    hl: f64,
    moving: &[usize],
) -> Result<Vec<LpAxis>> {
    let nf = (nl - 1) * LP_SUB + 1;
    let hf = hl / LP_SUB as f64;
    let s: Vec<f64> =
        (0..nf).map(|i| if i + 1 == nf { grid.s0 + grid.length } else { grid.s0 + hf * i as f64 }).collect();
    let q = path.joints(machine, &s, grid.prev)?;
    let at = |k: isize, a: usize| -> f64 {
        if k < 0 {
            q[0][a] + k as f64 * (q[1][a] - q[0][a])
        } else if k as usize >= nf {
            q[nf - 1][a] + (k - nf as isize + 1) as f64 * (q[nf - 1][a] - q[nf - 2][a])
        } else {
            q[k as usize][a]
        }
    };
    let sub = LP_SUB as isize;
    Ok(moving
        .iter()
        .map(|&a| {
            let mut ax = LpAxis { qs: vec![0.0; nl], qss: vec![0.0; nl], qsss: vec![[0.0; jerk_lp::SPANS]; nl] };
            for i in 0..nl {
                let c = i as isize * sub;
                let (m1, z, p1) = (at(c - sub, a), at(c, a), at(c + sub, a));
                ax.qs[i] = (p1 - m1) / (2.0 * hl);
                ax.qss[i] = (p1 - 2.0 * z + m1) / (hl * hl);
                for (k, out) in ax.qsss[i].iter_mut().enumerate() {
                    let m = k as isize + 1;
                    let d = hf * m as f64;
                    *out = (at(c + 2 * m, a) - 2.0 * at(c + m, a) + 2.0 * at(c - m, a) - at(c - 2 * m, a))
                        / (2.0 * d * d * d);
                }
            }
            ax
        })
        .collect())
}
