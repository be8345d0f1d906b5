//! Time-optimal jerk-limited feed profile on an arc-length grid by sequential
//! linear programming in b = ṡ² (the "pseudo-jerk" linearisation of the
//! time-optimal path-following problem; cf. Erkorkmaz et al. 2017, Fan et al.
//! 2013).
//!
//! # Why this form
//! With b(s) = ṡ², along a joint path q(s) the axis quantities are
//! - velocity  q_s ṡ                      (b ≤ (V/|q_s|)²: a bound),
//! - acceleration q_s b'/2 + q_ss b       (linear in b),
//! - jerk ṡ·(q_s b''/2 + 3/2 q_ss b' + q_sss b)   (linear in b but for ṡ = √b).
//!
//! Replacing √b in the jerk by √U, where U ≥ b is imposed as a constraint, makes
//! the jerk bound conservative *and linear*: any solution of the LP satisfies the
//! true constraints. The bound U is then moved toward the solution and the LP
//! solved again (each solution is feasible; the best one is kept), which removes
//! most of the conservatism where jerk binds.
//!
//! # Sampling at T_e
//! The time profile built from b has a piecewise-constant s̈ per grid cell. Where
//! a cell lasts longer than T_e (slow motion: starts, stops) one acceleration
//! step is seen by a single (2.30) jerk difference, as Δs̈/T_e × ≤ 3/4 (the peak
//! of the quadratic B-spline of the third difference); a moving average of
//! the samples over T_f spreads it over T_f instead. Using
//! ṡ_eff = max(√U, h/T_step), T_step = max(T_f, T_e/(3/4)), in the jerk rows
//! bounds that step by J·T_step too, so the rows speak for the sampled
//! setpoints, not only for the continuous profile.
//!
//! The grid's first and last points are at rest (b = 0), with s̈ = 0 outside the
//! section (the machine rests before and after).
//!
//! Each LP is solved by the banded interior-point method of
//! [`super::banded_ipm`] (every row is a stencil over three neighbouring
//! grid points); its answer lies inside every row, so each round's b is
//! feasible as the U update above assumes.

use std::str::FromStr;

use crate::errors::{OgaError, Result};

use super::banded_ipm::{self, BandRow, BandedLp};

/// One axis's signed geometric derivatives on the grid and its limits.
pub struct AxisPath<'a> {
    pub qs: &'a [f64],
    pub qss: &'a [f64],
    /// q_sss at each grid point by central differences over ±m·d, ±2m·d
    /// (d = [`Problem::span_unit`]) for m = 1..=[`SPANS`]: the (2.30) jerk
    /// difference sees the path's third derivative averaged over about
    /// 3ṡT_e, so the rows use the stencil of that width at the speed bound
    /// (a narrower one sees geometric detail the samples never see, a wider
    /// one misses what they do).
    pub qsss: &'a [[f64; SPANS]],
    /// A^max (with any planning margin), axis units/s².
    pub a: f64,
    /// J^max (with any planning margin), axis units/s³.
    pub j: f64,
}

/// Stencil widths of [`AxisPath::qsss`].
pub const SPANS: usize = 8;

/// The LP data of one rest-to-rest section.
pub struct Problem<'a> {
    /// Grid spacing, mm.
    pub h: f64,
    /// Time over which the sampled setpoints spread a step of s̈ between two
    /// cells, s: ≥ T_e/(3/4) (the peak of the (2.30) third-difference kernel
    /// is 3/(4T_e)), longer when the samples are filtered by a moving
    /// average.
    pub step_time: f64,
    /// Sampling period, s.
    pub te: f64,
    /// Unit d of the q_sss stencils, mm.
    pub span_unit: f64,
    /// Upper bound on b = ṡ² at each grid point from F and the axis V^max (and,
    /// for a tighter start, from the V/A-only profile), (mm/s)².
    pub upper: &'a [f64],
    /// Axes that move (|q_s| > 0 somewhere).
    pub axes: Vec<AxisPath<'a>>,
    /// Per grid point, factors (≤ 1) on every axis's A^max and J^max: the
    /// planner lowers them locally where the sampled setpoints still exceed a
    /// limit (the grid's stencils only approximate the path between points).
    pub ascale: &'a [f64],
    pub jscale: &'a [f64],
}

/// Relative |x × y| below which two rows' coefficient vectors count as
/// parallel (the stencils' rounding is ~1e-12; a row so dropped is met to
/// this fraction of its limit, which the planning margin covers).
const PARALLEL_TOL: f64 = 1e-9;

/// The interior-point method that solves each LP: `Banded` the
/// predictor–corrector on the banded normal equations ([`banded_ipm`],
/// default: O(n) per iteration), `Clarabel` the general sparse conic solver
/// (the reference; its answer may exceed a row by its tolerance).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LpSolver {
    Banded,
    Clarabel,
}

impl LpSolver {
    pub fn as_str(self) -> &'static str {
        match self {
            LpSolver::Banded => "banded",
            LpSolver::Clarabel => "clarabel",
        }
    }
}

impl FromStr for LpSolver {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<LpSolver> {
        match s {
            "banded" => Ok(LpSolver::Banded),
            "clarabel" => Ok(LpSolver::Clarabel),
            _ => Err(OgaError::UnknownOption {
                name: "lp_solver",
                expected: "\"banded\" or \"clarabel\"",
                got: s.to_owned(),
            }),
        }
    }
}

/// Options of [`solve`].
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// The LP solver.
    pub solver: LpSolver,
    /// LP rounds of the U update.
    pub rounds: usize,
    /// Initial σ of the U update (see [`solve`]).
    pub slack: f64,
    /// Stop when a round improves the traversal time by less than this fraction.
    pub rtol: f64,
    /// Give up (an error) once a round's projected traversal time reaches
    /// this, s ([`projected_time`]; infinite: never). The planner passes the
    /// time that would no longer beat its other candidates. Only for grids
    /// solved as one LP: a window's time is not the section's.
    pub give_up: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options { solver: LpSolver::Banded, rounds: 8, slack: 0.25, rtol: 2e-4, give_up: f64::INFINITY }
    }
}

/// What the rounds after one that took t (s) are taken to gain at most,
/// once the gains have begun to shrink: this many times that round's own
/// gain over the round before, ...
///
/// The gains shrink from round to round with the U update's σ (× 0.6 per
/// round: the rest of such a geometric series is 1.5× the last gain); the
/// first rounds can gain more than the one before them (a straight line:
/// 4 %, then 9 %), hence no projection before the gains shrink. A
/// projection, not a bound. On the LP rounds of the long-file benchmarks
/// and the bundled parts (984 sections, 5 068 rounds) it was exceeded 30
/// times, all on one 33-point section shape (2.1 % more after a round that
/// gained 0.3 %), where it did not reach the give-up time.
pub const REMAINING_GAIN: f64 = 2.0;

/// ... or this share of t, whichever is more (rounds that gain little can
/// be followed by a few that gain a little more).
pub const REMAINING_SHARE: f64 = 0.01;

/// The traversal time the sequential LP is projected to end at, at best,
/// after rounds that took `times` (s, in order): from the last round's
/// time t, the larger of [`REMAINING_GAIN`] × its gain and
/// [`REMAINING_SHARE`] × t off. Minus infinity (no projection) before a
/// third round, or while the last gain exceeds the one before it.
pub fn projected_time(times: &[f64]) -> f64 {
    let [before, previous, t] = match times {
        [.., a, b, c] => [*a, *b, *c],
        _ => return f64::NEG_INFINITY,
    };
    let gain = (previous - t).max(0.0);
    if gain > (before - previous).max(0.0) {
        return f64::NEG_INFINITY;
    }
    t - (REMAINING_GAIN * gain).max(REMAINING_SHARE * t)
}

/// Traversal time of a profile b on a grid of spacing h (piecewise-constant
/// s̈ per cell: Δt = 2h/(√b_i + √b_{i+1})), s.
pub fn traversal_time(b: &[f64], h: f64) -> f64 {
    b.windows(2).map(|w| 2.0 * h / (w[0].max(0.0).sqrt() + w[1].max(0.0).sqrt()).max(1e-300)).sum()
}

/// ṡ_eff of the jerk rows at each grid point for the bound U.
fn jerk_factor(u: &[f64], h: f64, step_time: f64) -> Vec<f64> {
    let slow = h / step_time;
    u.iter().map(|&x| x.max(0.0).sqrt().max(slow)).collect()
}

/// |q_s b''/2 + 3/2 q_ss b' + q_sss b| / J at grid point i (b = 0 outside the
/// grid: rest before and after).
/// The q_sss stencil index for the speed bound U_i.
fn span(p: &Problem, u: f64) -> usize {
    let m = (0.75 * u.max(0.0).sqrt() * p.te / p.span_unit).round() as usize;
    m.clamp(1, SPANS) - 1
}

fn jerk_use(ax: &AxisPath, jscale: f64, qsss: f64, b: &[f64], i: usize, h: f64) -> f64 {
    let n = b.len();
    let at = |k: isize| -> f64 {
        if k < 0 || k >= n as isize {
            0.0
        } else {
            b[k as usize]
        }
    };
    let ii = i as isize;
    let (bm, b0, bp) = (at(ii - 1), at(ii), at(ii + 1));
    (ax.qs[i] * (bp - 2.0 * b0 + bm) / (2.0 * h * h) + 1.5 * ax.qss[i] * (bp - bm) / (2.0 * h) + qsss * b0).abs()
        / (ax.j * jscale)
}

/// Solves the sequential LP from the starting bound `start` (clipped to
/// `p.upper`; pass `p.upper` itself for a cold start, or the bound returned by
/// an earlier solve of a nearby problem to warm-start); returns b at every
/// grid point (b[0] = b[n−1] = 0), the final bound U and the number of LP
/// solves.
///
/// Round k+1 uses U = min(U⁰, (1 + σ_k)·b^k, (f_i/r_i)²) where f_i is round k's
/// ṡ_eff and r_i ≤ 1 its largest jerk-row use by b^k: b^k stays feasible, so
/// Σ b never decreases, and U shrinks toward b where the pseudo-jerk binds
/// (loosening it) and grows by σ_k elsewhere. σ halves every round.
pub fn solve(p: &Problem, opts: &Options, start: &[f64]) -> Result<(Vec<f64>, Vec<f64>, usize)> {
    let n = p.upper.len();
    if n < 3 {
        return Ok((vec![0.0; n], p.upper.to_vec(), 0));
    }
    let u: Vec<f64> = p.upper.iter().zip(start).map(|(a, b)| a.max(0.0).min(b.max(0.0))).collect();
    let mut b = vec![0.0; n];
    let (bu, solves) = solve_range(p, opts, &u, &mut b, 1, n - 1)?;
    Ok((b, bu, solves))
}

/// The sequential LP on the free grid points `lo..hi` (1 ≤ lo < hi ≤ n − 1),
/// every other value of `b` given (rest, b = 0, beyond the grid). Rows at
/// the points lo − 1 ..= hi: those that involve a free point. `u` is the
/// starting bound at every grid point; returns the final bound (U of the best
/// round on lo − 1 ..= hi, `u` elsewhere) and writes the best round's b into
/// `b[lo..hi]`.
fn solve_range(
    p: &Problem,
    opts: &Options,
    u_start: &[f64],
    b: &mut [f64],
    lo: usize,
    hi: usize,
) -> Result<(Vec<f64>, usize)> {
    let n = p.upper.len();
    let (r0, r1) = (lo - 1, hi.min(n - 1));
    let mut u = u_start.to_vec();
    let mut best: Option<(f64, Vec<f64>, Vec<f64>)> = None;
    let mut solves = 0;
    let mut slack = opts.slack;
    let mut last_t = f64::INFINITY;
    let mut times = Vec::with_capacity(opts.rounds.max(1));
    for _ in 0..opts.rounds.max(1) {
        // A later round that the interior-point method cannot finish (its
        // bounds U tight against b) keeps the best earlier round: every
        // round's b is feasible.
        match solve_once(p, opts.solver, &u, b, lo, hi) {
            Ok(()) => solves += 1,
            Err(_) if best.is_some() => break,
            Err(e) => return Err(e),
        }
        let t = traversal_time(&b[r0..=r1], p.h);
        if best.as_ref().map_or(true, |(tb, _, _)| t < *tb) {
            best = Some((t, b[lo..hi].to_vec(), u[r0..=r1].to_vec()));
        }
        times.push(t);
        if projected_time(&times) >= opts.give_up {
            return Err(OgaError::input(
                "planner",
                format!(
                    "jerk-limited LP given up: round time {t:.6} s, projected no better than {:.6} s",
                    opts.give_up
                ),
            ));
        }
        let done = t >= last_t * (1.0 - opts.rtol);
        last_t = t;
        if done {
            break;
        }
        let f = jerk_factor(&u, p.h, p.step_time);
        for i in r0..=r1 {
            let r = p
                .axes
                .iter()
                .map(|ax| f[i] * jerk_use(ax, p.jscale[i], ax.qsss[i][span(p, u[i])], b, i, p.h))
                .fold(0.0, f64::max);
            let keep = if r > 0.0 { (f[i] / r).powi(2) } else { f64::INFINITY };
            // Growth where the bound U itself held b; shrink toward b elsewhere.
            let grow = if b[i] >= 0.999 * u[i] { 1.0 } else { slack };
            let u0 = p.upper[i].max(0.0);
            u[i] = u0.min((1.0 + grow) * b[i] + 1e-12 * u0).min(keep).max(b[i]);
        }
        slack = (slack * 0.6).max(0.01);
    }
    let (_, bb, ub) = best.expect("at least one round");
    b[lo..hi].copy_from_slice(&bb);
    u[r0..=r1].copy_from_slice(&ub);
    Ok((u, solves))
}

/// Overlapping windows of the LP grid for [`solve_windowed`].
#[derive(Debug, Clone, Copy)]
pub struct Windows {
    /// Free grid points per window, at most.
    pub size: usize,
    /// Points each window keeps (the rest of it is overlap: the next window
    /// plans it again, from the kept values on).
    pub keep: usize,
}

impl Windows {
    /// Start (first free point) of every window of a grid of `n` points.
    fn starts(&self, n: usize) -> Vec<usize> {
        let mut out = vec![1];
        while out.last().unwrap() + self.size < n - 1 {
            out.push(out.last().unwrap() + self.keep);
        }
        out
    }
}

/// Points after a window's kept part whose bound U the next window starts
/// from (the jerk rows there saw the kept values); beyond them the next
/// window starts from `start`, not from the low U of this window's final
/// stop.
const HANDOVER: usize = 8;

/// [`solve`] on a grid too long for one LP: a receding horizon of windows of
/// at most `win.size` free points. Window k plans its points as far as
/// `win.size` ahead, coming to rest at its end (so whatever it keeps can
/// always be continued: at worst by its own stop), and keeps the first
/// `win.keep`; window k+1 starts from the two last kept values of b (its
/// acceleration and jerk rows at the joint see them) and from the bound U
/// of window k there. Boundary speeds are thus consistent by construction,
/// and the plan of a point is decided with `win.size − win.keep` points of
/// look-ahead.
///
/// `reuse`: the b and U of an earlier call with the same windows, and the
/// first grid point whose data (bounds, scales) changed since: windows that
/// end before it keep their earlier result (the planner's repairs are
/// local). Grids that fit one window are solved by [`solve`] as a whole.
pub fn solve_windowed(
    p: &Problem,
    opts: &Options,
    start: &[f64],
    win: Windows,
    reuse: Option<(&[f64], &[f64], usize)>,
) -> Result<(Vec<f64>, Vec<f64>, usize)> {
    let n = p.upper.len();
    if n < win.size + 2 || n < 3 {
        return solve(p, opts, start);
    }
    let opts = &Options { give_up: f64::INFINITY, ..*opts };
    let start: Vec<f64> = p.upper.iter().zip(start).map(|(a, b)| a.max(0.0).min(b.max(0.0))).collect();
    let mut u = start.clone();
    let mut b = vec![0.0; n];
    let mut solves = 0;
    let starts = win.starts(n);
    let mut reusing = reuse.is_some();
    for (k, &lo) in starts.iter().enumerate() {
        let last = k + 1 == starts.len();
        let hi = if last { n - 1 } else { lo + win.size };
        let keep_end = if last { n - 1 } else { starts[k + 1] };
        if let Some((rb, ru, changed)) = reuse {
            // rows lo−1 ..= hi and their stencils (±1) use data up to hi + 1
            reusing = reusing && (hi + 2).min(n) <= changed;
            if reusing {
                b[lo..keep_end].copy_from_slice(&rb[lo..keep_end]);
                u[lo - 1..keep_end].copy_from_slice(&ru[lo - 1..keep_end]);
                continue;
            }
        }
        // the window's final stop: b = 0 from hi on
        for x in &mut b[hi..] {
            *x = 0.0;
        }
        let (uw, s) = solve_range(p, opts, &u, &mut b, lo, hi)?;
        solves += s;
        let hand = if last { n } else { (keep_end + HANDOVER).min(hi) };
        u[lo - 1..hand].copy_from_slice(&uw[lo - 1..hand]);
        u[hand..].copy_from_slice(&start[hand..]);
    }
    Ok((b, u, solves))
}

/// One LP: max Σ w_i b_i over the free points `lo..hi` subject to b ≤ U
/// and the linear acceleration and pseudo-jerk rows at the points
/// lo − 1 ..= hi that involve a free point; the other values of `b` are
/// given. Writes the solution into `b[lo..hi]`.
fn solve_once(p: &Problem, solver: LpSolver, u: &[f64], b: &mut [f64], lo: usize, hi: usize) -> Result<()> {
    let n = u.len();
    let (lp, scale) = build_lp(p, u, b, lo, hi);
    let x = match solver {
        LpSolver::Banded => {
            banded_ipm::solve(&lp, &banded_ipm::Settings::default()).map(|s| s.x).map_err(|e| e.to_string())
        }
        LpSolver::Clarabel => banded_ipm::solve_reference(&lp),
    }
    .map_err(|e| {
        OgaError::input(
            "planner",
            format!("jerk-limited LP did not solve ({e}) on grid points {lo}..{hi} of a section of {n} grid points"),
        )
    })?;
    // The banded solver's x lies inside every row (see `banded_ipm`) and
    // inside the box [0, U/scale]; the clamp only removes the padding
    // variables' and Clarabel's tolerance.
    for i in lo..hi {
        b[i] = (x[i - lo] * scale).clamp(0.0, u[i]);
    }
    Ok(())
}

/// Width of the LP rows: a stencil over b_{i−1}, b_i, b_{i+1}.
const ROW_WIDTH: usize = 3;

/// The LP of [`solve_once`] on the free points `lo..hi` (columns
/// 0..hi − lo, padded with free dummy columns to at least [`ROW_WIDTH`]) in
/// x = b/scale, every row divided by its limit; returns it and the scale.
fn build_lp(p: &Problem, u: &[f64], b: &[f64], lo: usize, hi: usize) -> (BandedLp<ROW_WIDTH>, f64) {
    let n = u.len();
    let h = p.h;
    let nv = hi - lo;
    let ncol = nv.max(ROW_WIDTH);
    let (r0, r1) = (lo - 1, hi.min(n - 1));
    let col = |i: isize| -> Option<usize> { (i >= lo as isize && i < hi as isize).then(|| (i - lo as isize) as usize) };
    let known = |i: isize| -> f64 {
        if i < 0 || i >= n as isize {
            0.0
        } else {
            b[i as usize]
        }
    };
    // Variables x = b/scale and rows divided by their limit: every bound is
    // O(1), which the interior-point method needs (raw b is up to 10⁴ (mm/s)²
    // and the jerk coefficients ~10⁵).
    let scale = u[r0..=r1].iter().cloned().fold(0.0, f64::max).max(1e-12);
    // 0 ≤ b_i ≤ U_i; a bound U_i = 0 (or below the solver's resolution) is
    // widened to 1e-15·scale, which the caller's clamp to U removes.
    let mut upper: Vec<f64> = u[lo..hi].iter().map(|&ui| (ui / scale).max(1e-15)).collect();
    upper.resize(ncol, 1.0);
    let lower = vec![0.0; ncol];
    let factor = jerk_factor(u, h, p.step_time);
    // The acceleration and jerk rows of axis `ax` at point i: coefficients
    // on b_{i−1}, b_i, b_{i+1}, and their limits.
    let rows_at = |ax: &AxisPath, i: usize| -> ([f64; 3], [f64; 3], f64, f64) {
        let (qs, qss) = (ax.qs[i], ax.qss[i]);
        // acceleration: q_s (b_{i+1} − b_{i−1})/(4h) + q_ss b_i
        let acc = [-qs / (4.0 * h), qss, qs / (4.0 * h)];
        // jerk: ṡ_eff (q_s b''/2 + 3/2 q_ss b' + q_sss b)
        let f = factor[i];
        let qsss = ax.qsss[i][span(p, u[i])];
        let jerk = [
            f * (qs / (2.0 * h * h) - 1.5 * qss / (2.0 * h)),
            f * (-qs / (h * h) + qsss),
            f * (qs / (2.0 * h * h) + 1.5 * qss / (2.0 * h)),
        ];
        (acc, jerk, ax.a * p.ascale[i], ax.j * p.jscale[i])
    };
    // A row parallel (up to sign) to a longer one of another axis at the
    // same point is implied by it (both are −1 ≤ row ≤ 1): dropped. On a
    // straight stretch every axis's rows are parallel (a 3+2 line: one axis
    // instead of three), which shrinks the interior-point system.
    let na = p.axes.len();
    let mut keep = vec![[true; 2]; (r1 - r0 + 1) * na];
    if na > 1 {
        let parallel = |x: &[f64; 3], y: &[f64; 3]| {
            let c = [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]];
            let n2 = |v: &[f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            n2(&c) <= PARALLEL_TOL * PARALLEL_TOL * n2(x) * n2(y)
        };
        let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let mut rows: Vec<[[f64; 3]; 2]> = Vec::with_capacity(na);
        for i in r0..=r1 {
            rows.clear();
            rows.extend(p.axes.iter().map(|ax| {
                let (acc, jerk, al, jl) = rows_at(ax, i);
                [acc.map(|v| v / al), jerk.map(|v| v / jl)]
            }));
            for kind in 0..2 {
                let row = |a: usize| &rows[a][kind];
                for a in 0..na {
                    let la = norm(row(a));
                    let dominated = (0..na).any(|b| {
                        let lb = norm(row(b));
                        b != a && (lb > la || (lb == la && b < a)) && parallel(row(a), row(b))
                    });
                    keep[(i - r0) * na + a][kind] = !dominated;
                }
            }
        }
    }
    let mut rows = Vec::with_capacity((r1 - r0 + 1) * na * 2);
    for (ai, ax) in p.axes.iter().enumerate() {
        for i in r0..=r1 {
            let ii = i as isize;
            let (acc, jerk, al, jl) = rows_at(ax, i);
            let [keep_acc, keep_jerk] = keep[(i - r0) * na + ai];
            // the row's columns: i − 1 ..= i + 1, shifted into 0..ncol
            let first = (ii - 1 - lo as isize).clamp(0, (ncol - ROW_WIDTH) as isize) as usize;
            for (terms, lim, wanted) in [(acc, al, keep_acc), (jerk, jl, keep_jerk)] {
                let idx = [ii - 1, ii, ii + 1];
                if !wanted || (0..3).all(|k| col(idx[k]).is_none() || terms[k] == 0.0) {
                    continue;
                }
                // −1 ≤ (Σ_free v·b + Σ_given v·b)/lim ≤ 1
                let mut coef = [0.0; ROW_WIDTH];
                let mut given = 0.0;
                for k in 0..3 {
                    match col(idx[k]) {
                        Some(c) => coef[c - first] += terms[k] * scale / lim,
                        None => given += terms[k] * known(idx[k]),
                    }
                }
                let g = given / lim;
                rows.push(BandRow { start: first, coef, lo: -1.0 - g, hi: 1.0 - g });
            }
        }
    }
    // Maximise Σ w_i b_i with w_i ∝ B_i^(−3/2) at the section's speed bound
    // B = `p.upper` (floored at the slow-motion speed h/T_step): the
    // sensitivity of the traversal time to b_i (dt/db = −h/2 · b^(−3/2) per
    // point). With jerk rows the feasible set has no pointwise-largest
    // element, and plain Σ b trades a notch at a slow point (b → 0: seconds
    // lost) for a little more speed beside it (milliseconds gained). The
    // bound, not the round's U, so that the weights stay fixed while U
    // closes in on b. Scaled by the fastest point's weight: a uniform bound
    // gives exactly −1/n per point (per point so the objective is O(1)).
    let floor = (h / p.step_time).powi(2);
    let w: Vec<f64> = p.upper[lo..hi].iter().map(|&ui| ui.max(floor).powf(-1.5)).collect();
    let wmin = w.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut c: Vec<f64> = w.iter().map(|wi| -(wi / wmin) / nv as f64).collect();
    c.resize(ncol, 0.0);
    (BandedLp { c, lower, upper, rows }, scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The data of a straight single-axis move (q_s = 1, no curvature) with
    /// the speed bound `upper`, sampled at T_e = 10 ms.
    struct Line {
        qs: Vec<f64>,
        zero: Vec<f64>,
        zero3: Vec<[f64; SPANS]>,
        ones: Vec<f64>,
        upper: Vec<f64>,
    }

    impl Line {
        fn new(upper: Vec<f64>) -> Line {
            let n = upper.len();
            Line { qs: vec![1.0; n], zero: vec![0.0; n], zero3: vec![[0.0; SPANS]; n], ones: vec![1.0; n], upper }
        }

        /// The LP on a grid of spacing `h` (mm) with the axis limits `a`, `j`.
        fn problem(&self, h: f64, a: f64, j: f64) -> Problem<'_> {
            Problem {
                h,
                step_time: 0.01 / 0.75,
                te: 0.01,
                span_unit: h,
                upper: &self.upper,
                axes: vec![AxisPath { qs: &self.qs, qss: &self.zero, qsss: &self.zero3, a, j }],
                ascale: &self.ones,
                jscale: &self.ones,
            }
        }
    }

    /// A quarter circle of radius `r` (mm) traversed by two axes X, Y, with
    /// the speed bound `v` (mm/s): curvature couples the acceleration and
    /// jerk rows of both axes (none is dropped as parallel).
    struct Arc {
        qs: [Vec<f64>; 2],
        qss: [Vec<f64>; 2],
        qsss: [Vec<[f64; SPANS]>; 2],
        ones: Vec<f64>,
        upper: Vec<f64>,
    }

    impl Arc {
        fn new(r: f64, v: f64, h: f64) -> Arc {
            let n = (0.5 * std::f64::consts::PI * r / h) as usize + 1;
            let th = |i: usize| i as f64 * h / r;
            let qs = [(0..n).map(|i| -th(i).sin()).collect(), (0..n).map(|i| th(i).cos()).collect()];
            let qss = [(0..n).map(|i| -th(i).cos() / r).collect(), (0..n).map(|i| -th(i).sin() / r).collect()];
            let qsss = [
                (0..n).map(|i| [th(i).sin() / (r * r); SPANS]).collect(),
                (0..n).map(|i| [-th(i).cos() / (r * r); SPANS]).collect(),
            ];
            Arc { qs, qss, qsss, ones: vec![1.0; n], upper: vec![v * v; n] }
        }

        fn problem(&self, h: f64, a: f64, j: f64) -> Problem<'_> {
            Problem {
                h,
                step_time: 0.01 / 0.75,
                te: 0.01,
                span_unit: h,
                upper: &self.upper,
                axes: (0..2)
                    .map(|k| AxisPath { qs: &self.qs[k], qss: &self.qss[k], qsss: &self.qsss[k], a, j })
                    .collect(),
                ascale: &self.ones,
                jscale: &self.ones,
            }
        }
    }

    /// The banded interior-point solver against Clarabel on the jerk LPs
    /// of a curved section: the first LP of the whole grid, and a window
    /// whose first points are given by an earlier solution (the windowed
    /// planner's joint): same optimum to 1e-6 (relative), and the banded
    /// answer inside every row exactly; the whole sequential LP gives the
    /// same traversal time with either solver to 1e-4.
    #[test]
    fn banded_solver_matches_clarabel_on_jerk_lps() {
        use crate::feedrate::banded_ipm::tests::feasible;
        let h = 0.1;
        let arc = Arc::new(20.0, 80.0, h);
        let p = arc.problem(h, 1000.0, 5000.0);
        let n = arc.upper.len();
        let (b_full, u_full, _) = solve(&p, &Options::default(), &arc.upper).unwrap();
        for (lo, hi) in [(1, n - 1), (n / 3, n - 1)] {
            let mut b = b_full.clone();
            for x in &mut b[lo..hi] {
                *x = 0.0;
            }
            let (lp, _) = build_lp(&p, &u_full, &b, lo, hi);
            let sol = banded_ipm::solve(&lp, &banded_ipm::Settings::default()).unwrap();
            assert!(feasible(&lp, &sol.x), "window {lo}..{hi}: banded answer outside a row");
            let x_ref = banded_ipm::solve_reference(&lp).unwrap();
            let obj_ref: f64 = lp.c.iter().zip(&x_ref).map(|(c, x)| c * x).sum();
            assert!(
                (sol.objective - obj_ref).abs() <= 1e-6 * obj_ref.abs().max(1.0),
                "window {lo}..{hi}: banded {} vs Clarabel {obj_ref}",
                sol.objective
            );
        }
        let clarabel = Options { solver: LpSolver::Clarabel, ..Options::default() };
        let (b_ref, _, _) = solve(&p, &clarabel, &arc.upper).unwrap();
        let (t, t_ref) = (traversal_time(&b_full, h), traversal_time(&b_ref, h));
        assert!((t - t_ref).abs() <= 1e-4 * t_ref, "SLP time banded {t} s vs Clarabel {t_ref} s");
    }

    /// Per-solve time of the banded solver and of Clarabel on the same
    /// jerk LPs (a 300 mm two-axis arc, 3000 grid points, and a window of
    /// it after given points; a 300 mm straight line): a benchmark, run by
    /// `benchmarks/bench_lp_solvers.py` (ignored in the test suite; no
    /// timing is asserted). Prints the times and their ratio.
    #[test]
    #[ignore]
    fn lp_solver_speed() {
        use std::time::Instant;
        let h = 0.1;
        let arc = Arc::new(300.0 / (0.5 * std::f64::consts::PI), 80.0, h);
        let line = Line::new(vec![2500.0; 3001]);
        let cases: Vec<(&str, Problem)> =
            vec![("arc, 2 axes", arc.problem(h, 1000.0, 5000.0)), ("line, 1 axis", line.problem(h, 1000.0, 5000.0))];
        println!(
            "| LP | variables | rows | banded iterations | banded (ms) | Clarabel (ms) | Clarabel / banded | objective rel. diff |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for (name, p) in &cases {
            let n = p.upper.len();
            let (b_full, u_full, _) = solve(p, &Options::default(), p.upper).unwrap();
            for (what, lo) in [("whole", 1), ("window after given points", n / 3)] {
                let mut b = b_full.clone();
                for x in &mut b[lo..n - 1] {
                    *x = 0.0;
                }
                let (lp, _) = build_lp(p, &u_full, &b, lo, n - 1);
                let reps = 5;
                let t0 = Instant::now();
                let mut sol = None;
                for _ in 0..reps {
                    sol = Some(banded_ipm::solve(&lp, &banded_ipm::Settings::default()).unwrap());
                }
                let tb = t0.elapsed().as_secs_f64() / reps as f64;
                let t0 = Instant::now();
                let mut x_ref = Vec::new();
                for _ in 0..reps {
                    x_ref = banded_ipm::solve_reference(&lp).unwrap();
                }
                let tc = t0.elapsed().as_secs_f64() / reps as f64;
                let obj_ref: f64 = lp.c.iter().zip(&x_ref).map(|(c, x)| c * x).sum();
                let sol = sol.unwrap();
                let obj = sol.objective;
                println!(
                    "| {name}, {what} | {} | {} | {} | {:.2} | {:.2} | {:.0} | {:.1e} |",
                    lp.c.len(),
                    lp.rows.len(),
                    sol.iterations,
                    1e3 * tb,
                    1e3 * tc,
                    tc / tb,
                    (obj - obj_ref).abs() / obj_ref.abs()
                );
            }
        }
    }

    #[test]
    fn lp_solver_parses_and_names_itself() {
        for s in ["banded", "clarabel"] {
            assert_eq!(s.parse::<LpSolver>().unwrap().as_str(), s);
        }
        let e = "osqp".parse::<LpSolver>().unwrap_err().to_string();
        assert_eq!(e, "`lp_solver` must be \"banded\" or \"clarabel\", got \"osqp\"");
    }

    /// A straight single-axis move: the jerk-limited rest-to-rest time with
    /// V, A, J is known in closed form (third-order S-curve).
    #[test]
    fn straight_line_close_to_the_s_curve_time() {
        let (len, v, a, j) = (100.0f64, 50.0f64, 1000.0f64, 5000.0f64);
        let h = 0.05;
        let n = (len / h) as usize + 1;
        let line = Line::new(vec![v * v; n]);
        let p = line.problem(h, a, j);
        let upper = &line.upper;
        let (b, _, _) = solve(&p, &Options::default(), upper).unwrap();
        let t = traversal_time(&b, h);
        // S-curve: v/a + a/j to reach v (a is reached: v ≥ a²/j), cruise the rest.
        let t_acc = v / a + a / j;
        let s_acc = v * t_acc / 2.0;
        let t_exact = 2.0 * t_acc + (len - 2.0 * s_acc) / v;
        assert!(t >= t_exact * 0.995, "faster than the exact S-curve: {t} vs {t_exact}");
        assert!(t <= t_exact * 1.05, "LP profile {t} s vs S-curve {t_exact} s");
    }

    /// Giving up: an SLP whose rounds are projected to end above `give_up`
    /// stops with an error naming it; one that ends below it (here by 5 %)
    /// runs every round and gives the same profile bit for bit as without
    /// the option. The projection itself: none before three rounds or while
    /// the gains grow, else the larger of twice the last gain and
    /// REMAINING_SHARE of the time off.
    #[test]
    fn give_up_stops_a_losing_slp_only() {
        assert_eq!(projected_time(&[2.0, 1.0]), f64::NEG_INFINITY);
        assert_eq!(projected_time(&[105.0, 104.0, 100.0]), f64::NEG_INFINITY);
        assert_eq!(projected_time(&[130.0, 120.0, 110.0, 100.0]), 80.0);
        assert!((projected_time(&[100.0, 99.5, 99.4]) - 98.406).abs() < 1e-12);
        assert!((projected_time(&[100.0, 99.0, 99.5]) - 98.505).abs() < 1e-12);
        let (len, v, a, j) = (100.0f64, 50.0f64, 1000.0f64, 5000.0f64);
        let h = 0.05;
        let line = Line::new(vec![v * v; (len / h) as usize + 1]);
        let p = line.problem(h, a, j);
        let (b, u, solves) = solve(&p, &Options::default(), &line.upper).unwrap();
        assert!(solves >= 2, "{solves} rounds: nothing to project");
        let t = traversal_time(&b, h);
        let near = Options { give_up: 1.05 * t, ..Options::default() };
        let (b2, u2, solves2) = solve(&p, &near, &line.upper).unwrap();
        assert_eq!((b2, u2, solves2), (b, u, solves));
        let far = Options { give_up: 0.9 * t, ..Options::default() };
        let e = solve(&p, &far, &line.upper).unwrap_err().to_string();
        assert!(e.contains("given up"), "{e}");
    }

    /// A second axis moving in proportion to the first (a straight line
    /// seen by two linear axes) with rows parallel to the first's: its rows
    /// are implied and dropped, the LP has the first axis's rows only and
    /// the same optimum as the first axis alone.
    #[test]
    fn parallel_rows_of_another_axis_are_implied() {
        let (len, v, a, j) = (20.0f64, 50.0f64, 1000.0f64, 5000.0f64);
        let h = 0.05;
        let n = (len / h) as usize + 1;
        let line = Line::new(vec![v * v; n]);
        let alone = line.problem(h, a, j);
        let half: Vec<f64> = line.qs.iter().map(|q| 0.5 * q).collect();
        let mut both = line.problem(h, a, j);
        both.axes.push(AxisPath { qs: &half, qss: &line.zero, qsss: &line.zero3, a, j });
        let (b1, _, _) = solve(&alone, &Options::default(), &line.upper).unwrap();
        let (b2, _, _) = solve(&both, &Options::default(), &line.upper).unwrap();
        assert_eq!(b1, b2);
        // a second axis that is not parallel (it turns: q_ss ≠ 0) keeps its rows and slows the move
        let bend = vec![1.0; n]; // q_ss b ≤ A: ṡ ≤ 31.6 mm/s
        let mut turning = line.problem(h, a, j);
        turning.axes.push(AxisPath { qs: &half, qss: &bend, qsss: &line.zero3, a, j });
        let (b3, _, _) = solve(&turning, &Options::default(), &line.upper).unwrap();
        assert!(traversal_time(&b3, h) > traversal_time(&b1, h) * 1.01);
    }

    /// The windowed receding horizon on a long straight move: the same
    /// S-curve time as one LP over the whole grid (within 0.5 %), never
    /// faster than the exact S-curve, and the profile continuous across the
    /// window joints (no speed jump between neighbouring points larger than
    /// the acceleration limit allows: |Δb| ≤ 2·A·h).
    #[test]
    fn windowed_matches_one_lp_on_a_long_line() {
        let (len, v, a, j) = (400.0f64, 50.0f64, 1000.0f64, 5000.0f64);
        let h = 0.1;
        let n = (len / h) as usize + 1;
        // a slow stretch in the middle (a slow block): 10 mm/s over 4 mm
        let line = Line::new((0..n).map(|i| if (i as f64 * h - 200.0).abs() < 2.0 { 100.0 } else { v * v }).collect());
        let p = line.problem(h, a, j);
        let upper = &line.upper;
        let (b1, _, _) = solve(&p, &Options::default(), upper).unwrap();
        let win = Windows { size: 900, keep: 700 };
        let (bw, uw, _) = solve_windowed(&p, &Options::default(), upper, win, None).unwrap();
        let (t1, tw) = (traversal_time(&b1, h), traversal_time(&bw, h));
        assert!(tw <= t1 * 1.005, "windowed {tw} s vs one LP {t1} s");
        let t_acc = v / a + a / j;
        let s_acc = v * t_acc / 2.0;
        let t_exact = 2.0 * t_acc + (len - 4.0 - 2.0 * s_acc) / v;
        assert!(tw >= t_exact * 0.995, "faster than possible: {tw} vs {t_exact}");
        assert!(bw.iter().zip(upper).all(|(b, u)| *b <= u * (1.0 + 1e-9)));
        assert!(bw.windows(2).all(|w| (w[1] - w[0]).abs() <= 2.0 * a * h * 1.01));
        assert!(bw[0] == 0.0 && bw[n - 1] == 0.0 && uw.len() == n);
        // re-solving with nothing changed reuses every window: same profile
        let (br, _, solves) = solve_windowed(&p, &Options::default(), &uw, win, Some((&bw, &uw, n))).unwrap();
        assert_eq!(solves, 0);
        assert_eq!(br, bw);
    }
}
