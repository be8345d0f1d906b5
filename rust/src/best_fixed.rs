//! Best fixed gains, the reference case r0 (thesis Ch.3 §1.3, Table 3.2):
//! the constant K^P, K^F per axis on the grid ΔK^P = 0.1, ΔK^F = 0.01 over the
//! admissible ranges with the smallest mean |ε_C| (3.4), under the constraints.
//!
//! Each axis's grid points are simulated once over the whole trajectory (axes
//! are independent). The full Cartesian product over three axes (~2·10^10
//! combinations) is too large, so the combinations are searched
//! 1. exhaustively on a coarse sub-grid (every `coarse_kp`-th K^P and
//!    `coarse_kf`-th K^F value of each axis) or, when that product is too
//!    large too (three axes and more), by coordinate descent on it from seeds and
//!    spread starts, then
//! 2. by exact coordinate descent on the full grid: each axis in turn scans
//!    its grid points with the others fixed, until a sweep changes nothing.
//!    After a coarse descent on a large grid, the scan covers one coarse
//!    stride around the current point, the window moving with it, and the
//!    points are simulated on demand (a fraction of the grid), from the
//!    coarse end and from the best common-gains point.
//!
//! Step 2 is exact per axis (per window); the combination is a local optimum
//! of the full grid. Tests compare it with brute force on reduced grids.
//! [`BestFixedOutcome::method`] says which path was used ("exhaustive" when
//! the product is small enough).

use std::sync::atomic::{AtomicU64, Ordering as AtomicOrdering};

use rayon::prelude::*;

use crate::constraints::{admissible_below, admissible_bounds, AxisLimits, RunningUtilisation, Utilisation};
use crate::drive::{AxisDrive, CurrentStats, DriveOptions, Gains};
use crate::errors::{OgaError, Result};
use crate::machine::{AxisId, Machine};
use crate::oga::TIE_RTOL;

/// Absolute tie tolerance of a mean |ε| metric, mm (1 nm).
pub const METRIC_ATOL: f64 = 1e-6;

/// A whole-trajectory metric on joint trajectories (mean |ε_C| (3.4) in practice).
pub trait PathMetric: Sync {
    fn metric(&self, q: &[[f64; 5]]) -> f64;
    /// [`PathMetric::metric`], allowed to stop early and return any value
    /// greater than `limit` once the result is known to exceed it (pruning).
    fn metric_bounded(&self, q: &[[f64; 5]], limit: f64) -> f64 {
        let _ = limit;
        self.metric(q)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedGridAxis {
    pub axis: AxisId,
    pub kp_range: [f64; 2],
    pub kf_range: [f64; 2],
    /// Gains whose response defines "already infeasible" for the relative rule
    /// (the machine's nominal gains, Table 3.3).
    pub reference: (f64, f64),
}

/// Full-grid combinations searched exhaustively at most (3 axes at the
/// default steps: about 10⁵).
pub const FIXED_EXHAUSTIVE_LIMIT: u64 = 200_000;
/// Coarse sub-grid combinations enumerated at most before step 1 becomes a
/// coordinate descent (and the grid is simulated on demand). Two axes at the
/// default steps (~4·10³ coarse combinations) are enumerated; three (~10⁵)
/// are not: on thesis_like_yza the enumeration and a full-grid descent from
/// its optimum took 9 468 simulations and 1.4·10⁵ evaluations to end at
/// 4.339 µm, the descent from spread starts with on-demand windows 2 782 and
/// 3·10⁴ to end at 3.771 µm (a coordinate descent from the coarse optimum
/// stops in a local optimum that the common-gains start avoids).
pub const FIXED_COARSE_LIMIT: u64 = 20_000;

/// Default [`FixedGridConfig::starts`]: spread starts of the coarse descent.
pub const FIXED_STARTS: usize = 32;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedGridConfig {
    pub dkp: f64,
    pub dkf: f64,
    /// Coarse sub-grid strides for step 1.
    pub coarse_kp: usize,
    pub coarse_kf: usize,
    /// Use plain exhaustive search when the product of grid sizes is at most this.
    pub exhaustive_limit: u64,
    /// Step 1 enumerates the coarse sub-grid when the product of its sizes is
    /// at most this, and runs a coordinate descent on it otherwise (three
    /// axes: ~10⁵ coarse combinations, five: ~60⁵ ≈ 10⁹).
    pub coarse_limit: u64,
    /// Extra starts of the coordinate descent, spread over the grid by a fixed
    /// pseudo-random sequence, on every level whose lists hold at most
    /// [`MULTISTART_POINTS`] points in all (the coarse grid; the full grid when small).
    pub starts: usize,
}

impl Default for FixedGridConfig {
    fn default() -> Self {
        FixedGridConfig {
            dkp: 0.1,
            dkf: 0.01,
            coarse_kp: 5,
            coarse_kf: 10,
            exhaustive_limit: FIXED_EXHAUSTIVE_LIMIT,
            coarse_limit: FIXED_COARSE_LIMIT,
            starts: FIXED_STARTS,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct BestFixedOutcome {
    pub kp: Vec<f64>,
    pub kf: Vec<f64>,
    pub metric: f64,
    /// "exhaustive" or "coarse-exhaustive + coordinate descent".
    pub method: String,
    /// Grid points per axis and how many passed the constraints.
    pub grid_sizes: Vec<usize>,
    pub admissible_sizes: Vec<usize>,
    pub simulations: u64,
    pub evaluations: u64,
    pub sweeps: usize,
}

/// Values lo, lo+d, … ≤ hi (rounded to the grid to avoid drift).
pub fn grid_values(range: [f64; 2], d: f64) -> Vec<f64> {
    let n = ((range[1] - range[0]) / d + 1e-9).floor() as usize;
    (0..=n).map(|i| ((range[0] + i as f64 * d) / d).round() * d).map(|v| (v * 1e12).round() / 1e12).collect()
}

/// One axis's grid; its points are simulated on demand ([`AxisGrid::simulate`]):
/// a descent on three or five axes needs a small part of it.
struct AxisGrid {
    gains: Vec<(f64, f64)>,
    /// Positions per point (empty until simulated, and for points that
    /// violate the constraints: no metric reads them).
    x: Vec<Vec<f64>>,
    simulated: Vec<bool>,
    /// Simulated points that satisfy the constraints, ascending.
    ok: Vec<usize>,
    /// The largest admissible utilisations: the relative rule against the
    /// reference gains' response.
    bounds: [f64; 5],
    /// K^F values per K^P row (point i is K^P row i / nkf, K^F column i % nkf).
    nkf: usize,
    simulations: u64,
}

/// Where an axis's setpoints and drive live, for on-demand simulation.
struct GridSource<'a> {
    te: f64,
    x_ref: &'a [f64],
    drive: AxisDrive,
    lim: AxisLimits,
}

impl GridSource<'_> {
    /// Positions x_0..x_{N−1} at constant gains (bit for bit `simulate_axis`),
    /// and whether they satisfy the constraints below `bounds`: the
    /// simulation stops at the first sample whose utilisation exceeds them
    /// (the verdict is then known, and the positions are not returned).
    fn simulate(&self, (kp, kf): (f64, f64), bounds: &[f64; 5]) -> (Option<Vec<f64>>, Utilisation) {
        let x_ref = self.x_ref;
        let mut st = self.drive.rest_state(x_ref[0]);
        let mut x = Vec::with_capacity(x_ref.len());
        x.push(st.x);
        let mut util = RunningUtilisation::new(&self.lim, self.te, [st.x; 3]);
        let g = Gains { kp, kf, kg: 1.0 };
        // The last sample's interval is not part of the response.
        for &xr in &x_ref[..x_ref.len() - 1] {
            let mut stats = CurrentStats::default();
            self.drive.step(&mut st, xr, g, &mut stats);
            x.push(st.x);
            util.push(st.x, &stats);
            if !admissible_below(&util.u, bounds) {
                return (None, util.u);
            }
        }
        (Some(x), util.u)
    }
}

impl AxisGrid {
    /// The grid of `ax` with only its reference gains simulated.
    fn new(src: &GridSource, ax: &FixedGridAxis, cfg: &FixedGridConfig) -> Result<AxisGrid> {
        let kps = grid_values(ax.kp_range, cfg.dkp);
        let kfs = grid_values(ax.kf_range, cfg.dkf);
        let gains: Vec<(f64, f64)> = kps.iter().flat_map(|&p| kfs.iter().map(move |&f| (p, f))).collect();
        let (_, reference_util) = src.simulate(ax.reference, &[f64::INFINITY; 5]);
        Ok(AxisGrid {
            x: vec![Vec::new(); gains.len()],
            simulated: vec![false; gains.len()],
            ok: Vec::new(),
            bounds: admissible_bounds(&reference_util, TIE_RTOL),
            nkf: kfs.len(),
            simulations: 1,
            gains,
        })
    }

    /// Simulates the points of `want` not simulated yet (in parallel) and
    /// records which satisfy the constraints.
    fn simulate(&mut self, src: &GridSource, want: &[usize]) -> Result<()> {
        let mut todo: Vec<usize> = want.iter().copied().filter(|&i| !self.simulated[i]).collect();
        todo.sort_unstable();
        todo.dedup();
        if todo.is_empty() {
            return Ok(());
        }
        let sims: Vec<Option<Vec<f64>>> =
            todo.par_iter().map(|&i| src.simulate(self.gains[i], &self.bounds).0).collect();
        for (i, x) in todo.iter().zip(sims) {
            self.simulated[*i] = true;
            if let Some(x) = x {
                self.x[*i] = x;
                self.ok.push(*i);
            }
        }
        self.ok.sort_unstable();
        self.simulations += todo.len() as u64;
        Ok(())
    }

    fn simulate_all(&mut self, src: &GridSource, ax: &FixedGridAxis) -> Result<()> {
        let all: Vec<usize> = (0..self.gains.len()).collect();
        self.simulate(src, &all)?;
        if self.ok.is_empty() {
            return Err(OgaError::input(ax.axis.name(), "no grid gain satisfies the constraints"));
        }
        Ok(())
    }

    /// The coarse-stride points of the grid.
    fn coarse_points(&self, cfg: &FixedGridConfig) -> Vec<usize> {
        (0..self.gains.len())
            .filter(|&i| (i / self.nkf) % cfg.coarse_kp == 0 && (i % self.nkf) % cfg.coarse_kf == 0)
            .collect()
    }

    /// The points within one coarse stride of point `c` (K^P and K^F).
    fn window(&self, c: usize, cfg: &FixedGridConfig) -> Vec<usize> {
        let (rp, rf) = ((c / self.nkf) as i64, (c % self.nkf) as i64);
        let rows = (self.gains.len() / self.nkf) as i64;
        let (wp, wf) = (cfg.coarse_kp as i64, cfg.coarse_kf as i64);
        let mut out = Vec::new();
        for p in (rp - wp).max(0)..=(rp + wp).min(rows - 1) {
            for f in (rf - wf).max(0)..=(rf + wf).min(self.nkf as i64 - 1) {
                out.push((p * self.nkf as i64 + f) as usize);
            }
        }
        out
    }
}

fn evaluate_bounded<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    idx: &[usize],
    limit: f64,
) -> f64 {
    let q: Vec<[f64; 5]> = (0..joints_ref.len())
        .map(|k| {
            let mut p = joints_ref[k];
            for (a, ax) in axes.iter().enumerate() {
                p[ax.axis.index()] = grids[a].x[idx[a]][k];
            }
            p
        })
        .collect();
    metric.metric_bounded(&q, limit)
}

/// Evaluates many index tuples in parallel with exact pruning: an entry is
/// abandoned (reported as +∞) once it provably exceeds the best complete value
/// by more than twice the tie tolerance, so `argmin` gives the same answer as
/// full evaluation.
fn evaluate_all<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    tuples: &[Vec<usize>],
    seed: f64,
) -> Vec<f64> {
    let best = AtomicU64::new(seed.max(0.0).to_bits());
    let slack = 1.0 + 2.0 * TIE_RTOL;
    let atol = 2.0 * METRIC_ATOL;
    tuples
        .par_iter()
        .map(|idx| {
            let limit = f64::from_bits(best.load(AtomicOrdering::Relaxed)) * slack + atol + f64::MIN_POSITIVE;
            let v = evaluate_bounded(metric, joints_ref, axes, grids, idx, limit);
            if v > limit {
                return f64::INFINITY;
            }
            best.fetch_min(v.max(0.0).to_bits(), AtomicOrdering::Relaxed);
            v
        })
        .collect()
}

/// Lowest metric; ties (within TIE_RTOL of the minimum) to the lowest index:
/// deterministic and independent of the evaluation order.
fn argmin(values: &[f64]) -> usize {
    let pairs: Vec<(f64, f64)> = values.iter().map(|&v| (v, 0.0)).collect();
    crate::oga::choose(&pairs, METRIC_ATOL)
}

fn exhaustive<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    lists: &[Vec<usize>],
) -> (Vec<usize>, f64, u64) {
    let sizes: Vec<usize> = lists.iter().map(|l| l.len()).collect();
    let total: usize = sizes.iter().product();
    let decode = |mut flat: usize| {
        let mut idx = vec![0; sizes.len()];
        for a in (0..sizes.len()).rev() {
            idx[a] = lists[a][flat % sizes[a]];
            flat /= sizes[a];
        }
        idx
    };
    let tuples: Vec<Vec<usize>> = (0..total).map(decode).collect();
    let values = evaluate_all(metric, joints_ref, axes, grids, &tuples, f64::INFINITY);
    let b = argmin(&values);
    (decode(b), values[b], total as u64)
}

/// Exact block-coordinate descent over the axes on the grid points `lists`:
/// each axis in turn scans all its points with the others fixed and moves to
/// the best when it is better beyond the tie tolerance, until a sweep changes
/// nothing. Returns the point, its value, the evaluations and the sweeps.
#[allow(clippy::too_many_arguments)]
fn descend<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    lists: &[Vec<usize>],
    mut idx: Vec<usize>,
    mut v: f64,
    pairs: bool,
) -> (Vec<usize>, f64, u64, usize) {
    let mut evaluations = 0u64;
    let mut sweeps = 0;
    loop {
        sweeps += 1;
        let mut changed = false;
        for a in 0..axes.len() {
            let tuples: Vec<Vec<usize>> = lists[a]
                .iter()
                .map(|&c| {
                    let mut t = idx.clone();
                    t[a] = c;
                    t
                })
                .collect();
            let values = evaluate_all(metric, joints_ref, axes, grids, &tuples, v);
            evaluations += values.len() as u64;
            let b = argmin(&values);
            let better = values[b] < v * (1.0 - TIE_RTOL) - METRIC_ATOL;
            if better && lists[a][b] != idx[a] {
                idx[a] = lists[a][b];
                v = values[b];
                changed = true;
            }
        }
        if !changed && pairs {
            // Blocks of two axes (their product) once the one-axis blocks are at a fixed point.
            for a in 0..axes.len() {
                for b in a + 1..axes.len() {
                    let tuples: Vec<Vec<usize>> = lists[a]
                        .iter()
                        .flat_map(|&ca| {
                            let idx = &idx;
                            lists[b].iter().map(move |&cb| {
                                let mut t = idx.clone();
                                t[a] = ca;
                                t[b] = cb;
                                t
                            })
                        })
                        .collect();
                    let values = evaluate_all(metric, joints_ref, axes, grids, &tuples, v);
                    evaluations += values.len() as u64;
                    let best = argmin(&values);
                    if values[best] < v * (1.0 - TIE_RTOL) - METRIC_ATOL && tuples[best] != idx {
                        idx = tuples[best].clone();
                        v = values[best];
                        changed = true;
                    }
                }
            }
        }
        if !changed || sweeps >= 20 {
            break;
        }
    }
    (idx, v, evaluations, sweeps)
}

/// The best "common gains" point on the grid points `lists`: for every
/// (K^P, K^F) of any axis's list, each axis at its point nearest it (grid steps
/// as the unit, ties to the lowest index). Matched axis dynamics keep the
/// contour error small, and a descent over one axis at a time cannot walk
/// there (moving one axis alone breaks the match). Returns the point, its
/// value and the evaluations.
fn common_gains_seed<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    lists: &[Vec<usize>],
    cfg: FixedGridConfig,
) -> (Vec<usize>, f64, u64) {
    let mut targets: Vec<(f64, f64)> =
        grids.iter().zip(lists).flat_map(|(g, l)| l.iter().map(|&i| g.gains[i])).collect();
    targets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    targets.dedup();
    let mut common: Vec<Vec<usize>> = targets
        .iter()
        .map(|&(kp, kf)| {
            grids
                .iter()
                .zip(lists)
                .map(|(g, list)| {
                    let d =
                        |i: &usize| ((g.gains[*i].0 - kp) / cfg.dkp).powi(2) + ((g.gains[*i].1 - kf) / cfg.dkf).powi(2);
                    *list.iter().min_by(|a, b| d(a).total_cmp(&d(b)).then(a.cmp(b))).expect("grid lists are not empty")
                })
                .collect()
        })
        .collect();
    common.dedup();
    let values = evaluate_all(metric, joints_ref, axes, grids, &common, f64::INFINITY);
    let ic = argmin(&values);
    (common[ic].clone(), values[ic], values.len() as u64)
}

/// A level of the grid takes the extra starts when its lists hold at most
/// this many points in all (one sweep of a descent evaluates that many).
pub const MULTISTART_POINTS: usize = 2_000;

/// The `n` extra starts on the points `lists`: a fixed pseudo-random sequence
/// (splitmix64), the same on every run and thread count.
fn spread_starts(lists: &[Vec<usize>], n: usize) -> Vec<Vec<usize>> {
    let mut state = 0x5EED_0F0A_u64;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    (0..n).map(|_| lists.iter().map(|l| l[(next() % l.len() as u64) as usize]).collect()).collect()
}

/// Multi-start descent: from every seed (and [`FixedGridConfig::starts`] spread
/// starts when the lists are small enough), a descent over single axes; the
/// best end (the first on a tie) then also descends with pairs of axes when
/// `pairs`. The cost of ε_C has many local optima of single and pair moves (the
/// axes' errors cancel only when several change together: from one end of the
/// 5-axis reduced test every move of 1–3 axes towards the optimum is 3–15×
/// worse); starts spread over the grid reach more basins. Returns the point,
/// its value, the evaluations and the sweeps.
#[allow(clippy::too_many_arguments)]
fn multistart<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    lists: &[Vec<usize>],
    seeds: Vec<(Vec<usize>, f64)>,
    cfg: FixedGridConfig,
    pairs: bool,
) -> (Vec<usize>, f64, u64, usize) {
    let mut evaluations = 0u64;
    let mut sweeps = 0;
    let mut seeds = seeds;
    let points: usize = lists.iter().map(|l| l.len()).sum();
    if points <= MULTISTART_POINTS && cfg.starts > 0 {
        let spread = spread_starts(lists, cfg.starts);
        let values = evaluate_all_full(metric, joints_ref, axes, grids, &spread);
        evaluations += values.len() as u64;
        seeds.extend(spread.into_iter().zip(values));
    }
    let mut best: Option<(Vec<usize>, f64)> = None;
    for (seed, v) in seeds {
        let (i, val, n, s) = descend(metric, joints_ref, axes, grids, lists, seed, v, false);
        evaluations += n;
        sweeps += s;
        if best.as_ref().map_or(true, |(_, bv)| val < bv * (1.0 - TIE_RTOL) - METRIC_ATOL) {
            best = Some((i, val));
        }
    }
    let (mut idx, mut v) = best.expect("at least one seed");
    if pairs {
        let (i, val, n, s) = descend(metric, joints_ref, axes, grids, lists, idx, v, true);
        evaluations += n;
        sweeps += s;
        (idx, v) = (i, val);
    }
    (idx, v, evaluations, sweeps)
}

/// Values of every tuple, without pruning (each is a start, not a rival).
fn evaluate_all_full<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    tuples: &[Vec<usize>],
) -> Vec<f64> {
    tuples.par_iter().map(|idx| evaluate_bounded(metric, joints_ref, axes, grids, idx, f64::INFINITY)).collect()
}

/// Step 1 when the coarse product is too large to enumerate: coordinate
/// descent over single axes and pairs of axes on the coarse sub-grid from
/// three seeds, the best end kept (the first on a tie): (a) each axis's coarse
/// point nearest its reference gains (grid steps as the unit), (b) each axis's
/// best coarse point with the other axes at seed (a) (the axes taken
/// independently), (c) the best "common gains" point: every axis at its coarse
/// point nearest the same (K^P, K^F) (matched axis dynamics keep the contour
/// error small, and one axis at a time cannot walk there).
fn coarse_descent<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &[AxisGrid],
    coarse: &[Vec<usize>],
    cfg: FixedGridConfig,
) -> (Vec<usize>, f64, u64) {
    let near: Vec<usize> = axes
        .iter()
        .zip(grids)
        .zip(coarse)
        .map(|((ax, g), list)| {
            let d = |i: &usize| {
                let (kp, kf) = g.gains[*i];
                ((kp - ax.reference.0) / cfg.dkp).powi(2) + ((kf - ax.reference.1) / cfg.dkf).powi(2)
            };
            // Lowest distance, ties to the lowest index: deterministic.
            *list.iter().min_by(|a, b| d(a).total_cmp(&d(b)).then(a.cmp(b))).expect("coarse lists are not empty")
        })
        .collect();
    let v_near = evaluate_all(metric, joints_ref, axes, grids, std::slice::from_ref(&near), f64::INFINITY)[0];
    let mut evaluations = 1u64;
    let mut independent = near.clone();
    for a in 0..axes.len() {
        let tuples: Vec<Vec<usize>> = coarse[a]
            .iter()
            .map(|&c| {
                let mut t = near.clone();
                t[a] = c;
                t
            })
            .collect();
        let values = evaluate_all(metric, joints_ref, axes, grids, &tuples, v_near);
        evaluations += values.len() as u64;
        independent[a] = coarse[a][argmin(&values)];
    }
    let v_ind = evaluate_all(metric, joints_ref, axes, grids, &[independent.clone()], f64::INFINITY)[0];
    evaluations += 1;
    // (c): the targets are every coarse (K^P, K^F) of any axis.
    let (seed_c, v_c, n) = common_gains_seed(metric, joints_ref, axes, grids, coarse, cfg);
    evaluations += n;
    let (i, val, n, _) = multistart(
        metric,
        joints_ref,
        axes,
        grids,
        coarse,
        vec![(near, v_near), (independent, v_ind), (seed_c, v_c)],
        cfg,
        true,
    );
    evaluations += n;
    (i, val, evaluations)
}

/// K^F step of the common-gains targets of the on-demand path.
pub const COMMON_KF_STEP: f64 = 0.05;

/// The common-gains points of the on-demand path: for every target (K^P on
/// the grid, K^F every [`COMMON_KF_STEP`]) within the axes' ranges, every axis
/// at its grid point nearest the target (simulated on demand); targets where
/// some axis's point violates the constraints are dropped. Matched axis
/// dynamics keep ε_C small, and the coarse grid can miss them between its
/// points. Returns the points and their values (every one evaluated in full).
fn on_demand_common_seed<M: PathMetric>(
    metric: &M,
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    grids: &mut [AxisGrid],
    srcs: &[GridSource],
    cfg: &FixedGridConfig,
) -> Result<(Vec<Vec<usize>>, Vec<f64>)> {
    let lo = |f: fn(&FixedGridAxis) -> [f64; 2]| axes.iter().map(|a| f(a)[0]).fold(f64::INFINITY, f64::min);
    let hi = |f: fn(&FixedGridAxis) -> [f64; 2]| axes.iter().map(|a| f(a)[1]).fold(f64::NEG_INFINITY, f64::max);
    let kps = grid_values([lo(|a| a.kp_range), hi(|a| a.kp_range)], cfg.dkp);
    let kfs = grid_values([lo(|a| a.kf_range), hi(|a| a.kf_range)], COMMON_KF_STEP.max(cfg.dkf));
    let nearest = |g: &AxisGrid, kp: f64, kf: f64| -> usize {
        let d = |i: usize| ((g.gains[i].0 - kp) / cfg.dkp).powi(2) + ((g.gains[i].1 - kf) / cfg.dkf).powi(2);
        (0..g.gains.len()).min_by(|&a, &b| d(a).total_cmp(&d(b)).then(a.cmp(&b))).expect("grids are not empty")
    };
    let mut points: Vec<Vec<usize>> = Vec::new();
    for &kp in &kps {
        for &kf in &kfs {
            let t: Vec<usize> = grids.iter().map(|g| nearest(g, kp, kf)).collect();
            if !points.contains(&t) {
                points.push(t);
            }
        }
    }
    for (a, (g, src)) in grids.iter_mut().zip(srcs).enumerate() {
        let want: Vec<usize> = points.iter().map(|t| t[a]).collect();
        g.simulate(src, &want)?;
    }
    points.retain(|t| t.iter().zip(grids.iter()).all(|(i, g)| g.ok.binary_search(i).is_ok()));
    let values = evaluate_all_full(metric, joints_ref, axes, grids, &points);
    Ok((points, values))
}

/// Best fixed gains over the grid; `x_ref[a]` are the setpoints of `axes[a]`,
/// `joints_ref` all five joints (for axes not simulated).
#[allow(clippy::too_many_arguments)]
pub fn best_fixed<M: PathMetric>(
    machine: &Machine,
    te: f64,
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[FixedGridAxis],
    cfg: FixedGridConfig,
    metric: &M,
    options: DriveOptions,
) -> Result<BestFixedOutcome> {
    if axes.is_empty() || x_ref.len() != axes.len() {
        return Err(OgaError::input("axes", "one setpoint sequence per axis is needed"));
    }
    if !(cfg.dkp > 0.0 && cfg.dkf > 0.0) {
        return Err(OgaError::input("grid", "grid steps must be > 0"));
    }
    for ax in axes {
        for (name, r) in [("kp", ax.kp_range), ("kf", ax.kf_range)] {
            if !(r[0].is_finite() && r[1].is_finite()) || r[0] > r[1] || r[0] < 0.0 {
                return Err(OgaError::input(
                    format!("{name}_{}", ax.axis.name()),
                    format!("inconsistent range [{}, {}] (gains are finite and >= 0)", r[0], r[1]),
                ));
            }
        }
        let (kp, kf) = ax.reference;
        if !(kp.is_finite() && kf.is_finite() && kp >= 0.0 && kf >= 0.0) {
            return Err(OgaError::input(
                format!("reference_{}", ax.axis.name()),
                format!("reference gains ({kp}, {kf}) must be finite and >= 0"),
            ));
        }
    }
    let srcs: Vec<GridSource> = axes
        .iter()
        .zip(x_ref)
        .map(|(ax, x)| {
            if x.len() < 2 {
                return Err(OgaError::input(ax.axis.name(), format!("need at least 2 setpoints, got {}", x.len())));
            }
            if let Some(k) = x.iter().position(|v| !v.is_finite()) {
                return Err(OgaError::input_at(ax.axis.name(), k, format!("setpoint is not finite ({})", x[k])));
            }
            Ok(GridSource {
                te,
                x_ref: x,
                drive: AxisDrive::new(machine, ax.axis, te, options)?,
                lim: AxisLimits::of(machine, ax.axis),
            })
        })
        .collect::<Result<_>>()?;
    crate::progress::start(axes.len() as u64 + 1);
    let mut grids: Vec<AxisGrid> = Vec::with_capacity(axes.len());
    for (ax, src) in axes.iter().zip(&srcs) {
        grids.push(AxisGrid::new(src, ax, &cfg)?);
    }
    // Large grids whose coarse product is too large to enumerate (three axes and more)
    // are simulated on demand: the coarse points, then windows around the
    // descent's path. Otherwise every point is simulated, as the exhaustive
    // and coarse-enumerated paths need.
    let grid_product = grids.iter().try_fold(1u64, |acc, g| acc.checked_mul(g.gains.len() as u64));
    let grid_points: usize = grids.iter().map(|g| g.gains.len()).sum();
    let mut on_demand = grid_points > MULTISTART_POINTS && !grid_product.is_some_and(|p| p <= cfg.exhaustive_limit);
    if on_demand {
        for ((g, src), ax) in grids.iter_mut().zip(&srcs).zip(axes) {
            let coarse = g.coarse_points(&cfg);
            g.simulate(src, &coarse)?;
            if g.ok.is_empty() {
                g.simulate_all(src, ax)?;
            }
        }
        let coarse_product = grids.iter().try_fold(1u64, |acc, g| acc.checked_mul(g.ok.len() as u64));
        on_demand = !coarse_product.is_some_and(|p| p <= cfg.coarse_limit);
    }
    for ((g, src), ax) in grids.iter_mut().zip(&srcs).zip(axes) {
        if !on_demand {
            g.simulate_all(src, ax)?;
        }
        crate::progress::advance(1);
        if crate::progress::cancelled() {
            return Err(OgaError::Cancelled);
        }
    }
    let product: u64 = if on_demand { u64::MAX } else { grids.iter().map(|g| g.ok.len() as u64).product() };
    let full_lists: Vec<Vec<usize>> = grids.iter().map(|g| g.ok.clone()).collect();
    let mut evaluations = 0u64;
    let (idx, value, method, sweeps) = if product <= cfg.exhaustive_limit {
        let (idx, v, n) = exhaustive(metric, joints_ref, axes, &grids, &full_lists);
        evaluations += n;
        (idx, v, "exhaustive".to_string(), 0)
    } else {
        // 1. the coarse sub-grid: enumerated, or a coordinate descent from seeds.
        let coarse: Vec<Vec<usize>> = axes
            .iter()
            .zip(&grids)
            .map(|(ax, g)| {
                let nkf = grid_values(ax.kf_range, cfg.dkf).len();
                let sub: Vec<usize> =
                    g.ok.iter()
                        .copied()
                        .filter(|&i| (i / nkf) % cfg.coarse_kp == 0 && (i % nkf) % cfg.coarse_kf == 0)
                        .collect();
                if sub.is_empty() {
                    g.ok.clone()
                } else {
                    sub
                }
            })
            .collect();
        let coarse_product = coarse.iter().try_fold(1u64, |acc, l| acc.checked_mul(l.len() as u64));
        let coarse_enumerated = coarse_product.is_some_and(|p| p <= cfg.coarse_limit);
        let (seed, seed_v, step1) = if coarse_enumerated {
            let (idx, v, n) = exhaustive(metric, joints_ref, axes, &grids, &coarse);
            evaluations += n;
            (idx, v, "coarse-exhaustive")
        } else {
            let (idx, v, n) = coarse_descent(metric, joints_ref, axes, &grids, &coarse, cfg);
            evaluations += n;
            (idx, v, "coarse coordinate descent")
        };
        if on_demand {
            // 2. coordinate descent on the full grid within one coarse stride
            // of the current point (its points simulated on demand), the
            // window moved to each end until the descent stays put.
            let mut sweeps = 0;
            let mut best: Option<(Vec<usize>, f64)> = None;
            let (common, common_v) = on_demand_common_seed(metric, joints_ref, axes, &mut grids, &srcs, &cfg)?;
            evaluations += common.len() as u64;
            let mut starts = vec![(seed, seed_v)];
            if let Some(b) = (!common.is_empty()).then(|| argmin(&common_v)) {
                starts.push((common[b].clone(), common_v[b]));
            }
            for (start, start_v) in starts {
                let (mut idx, mut v) = (start, start_v);
                loop {
                    let mut lists = Vec::with_capacity(axes.len());
                    for ((g, src), &c) in grids.iter_mut().zip(&srcs).zip(&idx) {
                        let window = g.window(c, &cfg);
                        g.simulate(src, &window)?;
                        lists
                            .push(window.into_iter().filter(|i| g.ok.binary_search(i).is_ok()).collect::<Vec<usize>>());
                    }
                    let (i, val, n, s) = descend(metric, joints_ref, axes, &grids, &lists, idx.clone(), v, false);
                    evaluations += n;
                    sweeps += s;
                    if i == idx {
                        break;
                    }
                    (idx, v) = (i, val);
                }
                if best.as_ref().map_or(true, |(_, bv)| v < bv * (1.0 - TIE_RTOL) - METRIC_ATOL) {
                    best = Some((idx, v));
                }
            }
            let (idx, v) = best.expect("two starts");
            let coarse_points: usize = coarse.iter().map(|l| l.len()).sum();
            let spread = if cfg.starts > 0 && coarse_points <= MULTISTART_POINTS {
                format!(" from {} spread starts", cfg.starts)
            } else {
                String::new()
            };
            let simulated: u64 = grids.iter().map(|g| g.simulations).sum();
            let method = format!(
                "{step1}{spread} + coordinate descent in moving windows of one coarse stride from its end \
                 and from the best common-gains point ({simulated} of {grid_points} grid points simulated)"
            );
            (idx, v, method, sweeps)
        } else {
            // 2. exact coordinate descent on the full grid from step 1's point and,
            // after a coarse descent, also from the best common-gains point of the
            // full grid (the coarse descent may end away from matched gains that
            // lie between coarse points) and from spread starts when the full grid
            // is small; the best end kept (the first on a tie).
            let mut seeds = vec![(seed, seed_v)];
            if !coarse_enumerated {
                let (seed, seed_v, n) = common_gains_seed(metric, joints_ref, axes, &grids, &full_lists, cfg);
                evaluations += n;
                seeds.push((seed, seed_v));
            }
            let full_cfg = if coarse_enumerated { FixedGridConfig { starts: 0, ..cfg } } else { cfg };
            let (idx, v, n, sweeps) = multistart(metric, joints_ref, axes, &grids, &full_lists, seeds, full_cfg, false);
            evaluations += n;
            let full_points: usize = full_lists.iter().map(|l| l.len()).sum();
            let coarse_points: usize = coarse.iter().map(|l| l.len()).sum();
            let spread = |points: usize| {
                if !coarse_enumerated && cfg.starts > 0 && points <= MULTISTART_POINTS {
                    format!(" from {} spread starts", cfg.starts)
                } else {
                    String::new()
                }
            };
            let method = format!("{step1}{} + coordinate descent{}", spread(coarse_points), spread(full_points));
            (idx, v, method, sweeps)
        }
    };
    Ok(BestFixedOutcome {
        kp: idx.iter().enumerate().map(|(a, &i)| grids[a].gains[i].0).collect(),
        kf: idx.iter().enumerate().map(|(a, &i)| grids[a].gains[i].1).collect(),
        metric: value,
        method,
        grid_sizes: grids.iter().map(|g| g.gains.len()).collect(),
        admissible_sizes: grids.iter().map(|g| g.ok.len()).collect(),
        simulations: grids.iter().map(|g| g.simulations).sum(),
        evaluations,
        sweeps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    struct MeanAbsTracking {
        refs: Vec<[f64; 5]>,
    }
    impl PathMetric for MeanAbsTracking {
        fn metric(&self, q: &[[f64; 5]]) -> f64 {
            // A coupled metric (axes interact through the norm), like ε_C.
            q.iter().zip(&self.refs).map(|(p, r)| ((p[1] - r[1]).powi(2) + (p[2] - r[2]).powi(2)).sqrt()).sum::<f64>()
                / q.len() as f64
        }
    }

    #[test]
    fn grid_values_are_exact_multiples() {
        let g = grid_values([0.9, 3.4], 0.1);
        assert_eq!(g.len(), 26);
        assert_eq!(g[0], 0.9);
        assert_eq!(*g.last().unwrap(), 3.4);
        assert_eq!(grid_values([0.0, 1.08], 0.01).len(), 109);
    }

    #[test]
    fn descent_finds_the_brute_force_optimum_on_a_reduced_grid() {
        let m = Machine::mikron_ucp710();
        let n = 150;
        let y: Vec<f64> = (0..n).map(|k| 8.0 * (1.0 - (k as f64 * 0.04).cos())).collect();
        let z: Vec<f64> = (0..n).map(|k| 3.0 * (k as f64 * 0.03).sin()).collect();
        let joints: Vec<[f64; 5]> = (0..n).map(|k| [0.0, y[k], z[k], 0.0, 0.0]).collect();
        let axes = [
            FixedGridAxis { axis: AxisId::Y, kp_range: [0.9, 2.9], kf_range: [0.5, 1.0], reference: (1.5, 1.0) },
            FixedGridAxis { axis: AxisId::Z, kp_range: [0.9, 2.7], kf_range: [0.5, 1.0], reference: (3.5, 1.0) },
        ];
        let metric = MeanAbsTracking { refs: joints.clone() };
        let x = vec![y, z];
        let brute = best_fixed(
            &m,
            0.006,
            &x,
            &joints,
            &axes,
            FixedGridConfig { dkp: 0.2, dkf: 0.05, ..Default::default() },
            &metric,
            DriveOptions::default(),
        )
        .unwrap();
        assert_eq!(brute.method, "exhaustive");
        let refined = best_fixed(
            &m,
            0.006,
            &x,
            &joints,
            &axes,
            FixedGridConfig {
                dkp: 0.2,
                dkf: 0.05,
                coarse_kp: 3,
                coarse_kf: 3,
                exhaustive_limit: 0,
                ..Default::default()
            },
            &metric,
            DriveOptions::default(),
        )
        .unwrap();
        assert_eq!(refined.method, "coarse-exhaustive + coordinate descent");
        assert_eq!((refined.kp.clone(), refined.kf.clone()), (brute.kp.clone(), brute.kf.clone()));
        assert!(refined.evaluations < brute.evaluations);
    }

    #[test]
    fn on_demand_windows_find_the_brute_force_optimum_and_simulate_part_of_the_grid() {
        // 21 x 51 + 19 x 51 = 2040 grid points (> MULTISTART_POINTS), coarse product
        // above coarse_limit = 0: the on-demand path, against full enumeration.
        let m = Machine::mikron_ucp710();
        let n = 150;
        let y: Vec<f64> = (0..n).map(|k| 8.0 * (1.0 - (k as f64 * 0.04).cos())).collect();
        let z: Vec<f64> = (0..n).map(|k| 3.0 * (k as f64 * 0.03).sin()).collect();
        let joints: Vec<[f64; 5]> = (0..n).map(|k| [0.0, y[k], z[k], 0.0, 0.0]).collect();
        let axes = [
            FixedGridAxis { axis: AxisId::Y, kp_range: [0.9, 2.9], kf_range: [0.5, 1.0], reference: (1.5, 1.0) },
            FixedGridAxis { axis: AxisId::Z, kp_range: [0.9, 2.7], kf_range: [0.5, 1.0], reference: (3.5, 1.0) },
        ];
        let metric = MeanAbsTracking { refs: joints.clone() };
        let x = vec![y, z];
        let run = |cfg: FixedGridConfig| {
            best_fixed(&m, 0.006, &x, &joints, &axes, cfg, &metric, DriveOptions::default()).unwrap()
        };
        let brute = run(FixedGridConfig { exhaustive_limit: u64::MAX, ..Default::default() });
        assert_eq!(brute.method, "exhaustive");
        let lazy = run(FixedGridConfig { exhaustive_limit: 0, coarse_limit: 0, ..Default::default() });
        assert!(lazy.method.contains("moving windows"), "{}", lazy.method);
        assert!(lazy.simulations < brute.simulations / 2, "{} of {}", lazy.simulations, brute.simulations);
        assert!(lazy.metric <= brute.metric * (1.0 + 1e-9) + METRIC_ATOL, "{} vs {}", lazy.metric, brute.metric);
        assert!(lazy.metric >= brute.metric * (1.0 - 1e-9) - METRIC_ATOL);
    }
}
