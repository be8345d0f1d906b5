//! Off-line Gain Adjustment: the searches of thesis Ch.2 §3.3–3.6.
//!
//! * [`oga_b`]: receding horizon of fixed length N; the candidates change the
//!   gain at the first instant only and hold it (2.59)–(2.61); the first gain
//!   is kept and the horizon recedes by one sample.
//! * [`oga_a`]: geometric horizons (Algorithm 1), a sinusoid-plus-constant gain
//!   template (2.46)–(2.49) whose amplitude H is searched on the grid U_a
//!   (2.51); all gains of the horizon are kept; no overlap.
//!
//! Both use axis separability (ARCHITECTURE.md): each axis is an independent
//! dynamic system, so every candidate of an axis is simulated once from a
//! snapshot of that axis, and only the contour error — which couples the axes —
//! is evaluated on the combinations. This gives exactly the choice that
//! simulating every combination would give (tested against [`Mode::BruteForce`]).
//!
//! Sample semantics: the gain value at instant k shapes x_{k+1}; a horizon
//! starting at instant k covers the gains k..k+N−1 and the positions
//! x_{k+1}..x_{k+N}.
//!
//! The loops are generic over the position controller ([`AxisLoop`]): the
//! P + FFW loop of Ch.2–3 ([`oga_a`], [`oga_b`]) or the RST/GPC loop of Ch.4 §3
//! with K^global after the controller ([`oga_a_loops`], [`oga_b_loops`] with
//! [`crate::axis_loop::RstLoop`]; only K^global can be tuned there).

use std::sync::atomic::{AtomicU64, Ordering as AtomicOrdering};

use rayon::prelude::*;

use crate::axis_loop::AxisLoop;
use crate::constraints::{admissible_below, admissible_bounds, AxisLimits, RunningUtilisation};
use crate::drive::{AxisDrive, CurrentStats, DriveOptions, Gains};
use crate::errors::{OgaError, Result};
use crate::kinematics::joint_sin_cos;
use crate::machine::{AxisId, Machine};

/// The contour-error part of the cost (2.23)–(2.24), evaluated on joint
/// trajectories. Implemented by the contour module on top of the FKT.
pub trait HorizonCost: Sync {
    type State: Clone + Send + Sync;
    /// State before sample 1 (sample 0 is the common rest pose).
    fn initial(&self) -> Self::State;
    /// Σ ε² over the joint points `q` (samples k+1, k+2, … of a horizon)
    /// following `state` (which has seen samples up to k).
    fn cost(&self, state: &Self::State, q: &[[f64; 5]]) -> f64;
    /// Moves the state past one actual sample.
    fn advance(&self, state: &mut Self::State, q: [f64; 5]);
    /// [`HorizonCost::cost`], allowed to stop early and return any value
    /// greater than `limit` once the partial sum exceeds it (pruning).
    fn cost_bounded(&self, state: &Self::State, q: &[[f64; 5]], limit: f64) -> f64 {
        let _ = limit;
        self.cost(state, q)
    }
    /// [`HorizonCost::cost_bounded`] of the `len` points `point(i)` = (q,
    /// (sin, cos) of q[3] and q[4] by `kinematics::joint_sin_cos`): the same
    /// value, with no buffer per call and no sine per call and point.
    fn cost_bounded_points(
        &self,
        state: &Self::State,
        len: usize,
        point: impl Fn(usize) -> ([f64; 5], [(f64, f64); 2]),
        limit: f64,
    ) -> f64 {
        let q: Vec<[f64; 5]> = (0..len).map(|i| point(i).0).collect();
        self.cost_bounded(state, &q, limit)
    }
    /// The signed per-point errors whose squares sum to [`HorizonCost::cost`],
    /// for the linearised pair screen (`linear_screen`); `None` when the cost
    /// has no such form (every pair block is then evaluated exactly).
    fn errors(&self, state: &Self::State, q: &[[f64; 5]]) -> Option<Vec<f64>> {
        let _ = (state, q);
        None
    }
}

/// Which gains an axis tunes (Fig 2.7 b–d, Ch.4 global gain).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tuned {
    /// Held fixed at its initial gains.
    None,
    Kp,
    Kf,
    Both,
    Global,
}

impl Tuned {
    pub const ALL: [Tuned; 5] = [Tuned::None, Tuned::Kp, Tuned::Kf, Tuned::Both, Tuned::Global];

    pub fn as_str(self) -> &'static str {
        match self {
            Tuned::None => "none",
            Tuned::Kp => "kp",
            Tuned::Kf => "kf",
            Tuned::Both => "both",
            Tuned::Global => "global",
        }
    }
}

impl std::str::FromStr for Tuned {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Tuned> {
        Tuned::ALL.into_iter().find(|t| t.as_str() == s).ok_or_else(|| {
            OgaError::input("tuned", format!("unknown gain selection {s:?} (kp, kf, both, global, none)"))
        })
    }
}

/// The variant of the search: OGA(a) (§2.3.6.1) or OGA(b) (§2.3.6.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    A,
    B,
}

impl Method {
    pub fn as_str(self) -> &'static str {
        match self {
            Method::A => "a",
            Method::B => "b",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Method> {
        [Method::A, Method::B]
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| OgaError::input("method", format!("unknown method {s:?} (a or b)")))
    }
}

/// One simulated axis of a search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchAxis {
    pub axis: AxisId,
    pub tuned: Tuned,
    /// Initial gains (2.45): K^P, K^F, K^global.
    pub initial: Gains,
    /// Admissible ranges (2.44), (4.4).
    pub kp_range: [f64; 2],
    pub kf_range: [f64; 2],
    pub kg_range: [f64; 2],
    /// λ^P, λ^F of (2.24)–(2.26) (λ^P also weighs K^global changes).
    pub lambda_p: f64,
    pub lambda_f: f64,
}

/// Candidate grid of (2.51)–(2.58).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// p0 of (2.53): number of potential values per gain (≥ 2).
    pub p0: usize,
    /// Variation factor T0 of (2.55), in (0, 1].
    pub t0: f64,
}

/// How the combinations are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Each axis's candidates simulated once; combinations share them.
    Separable,
    /// Every combination simulated in full (for tests: must agree exactly).
    BruteForce,
}

/// How a decision searches the product of the axes' admissible candidate sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Combination {
    /// Every combination: the exact choice, (p0²)^axes evaluations for "both".
    Exhaustive,
    /// Block-coordinate descent over the axes from the hold combination
    /// (`Runner::descent`): Σ per-axis candidates per sweep, never worse than
    /// holding, a local optimum of the product.
    Descent,
    /// Exhaustive up to [`Decide::exhaustive_limit`] combinations, descent above.
    Auto,
}

impl Combination {
    /// Every name [`FromStr`](std::str::FromStr) accepts (the job file and the
    /// Python layer offer these choices).
    pub const NAMES: [&'static str; 3] = ["auto", "exhaustive", "descent"];

    pub fn as_str(self) -> &'static str {
        match self {
            Combination::Exhaustive => "exhaustive",
            Combination::Descent => "descent",
            Combination::Auto => "auto",
        }
    }
}

impl std::str::FromStr for Combination {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Combination> {
        match s {
            "exhaustive" => Ok(Combination::Exhaustive),
            "descent" => Ok(Combination::Descent),
            "auto" => Ok(Combination::Auto),
            _ => Err(OgaError::input(
                "combination",
                format!("unknown combination method {s:?} (auto, exhaustive, descent)"),
            )),
        }
    }
}

/// Combinations per decision up to which [`Combination::Auto`] enumerates them
/// all (3 axes of OGA(b3), p0 = 5: 25³ = 15 625).
pub const EXHAUSTIVE_LIMIT: usize = 20_000;

/// Sweeps of the descent at most (each strictly lowers the cost; a cap against
/// pathological plateaus of the tolerance).
pub const MAX_DESCENT_SWEEPS: usize = 50;

/// Two-axis moves evaluated exactly per pair phase of a screened descent
/// ([`Decide::pair_screen`]).
pub const PAIR_SCREEN_TOP: usize = 32;

/// How the searches decide: the evaluation mode and the combination method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decide {
    pub mode: Mode,
    pub combination: Combination,
    /// For [`Combination::Auto`]: exhaustive up to this many combinations.
    pub exhaustive_limit: usize,
    /// The descent also moves blocks of two axes (their candidate product)
    /// once the one-axis blocks are at a fixed point.
    pub pairs: bool,
    /// With `pairs`: 0 evaluates every pair block exactly; n > 0 rates every
    /// two-axis move by the linearised estimate of `linear_screen` (from the
    /// per-point errors of the single-axis moves) and evaluates only the n
    /// best-rated exactly (the real cost decides).
    pub pair_screen: usize,
    /// At each descent decision whose product is at most [`MAX_COMBINATIONS`],
    /// also enumerate every combination and record the gap
    /// ([`SearchOutcome::gap`]); the descent's choice is still the one applied.
    pub gap_check: bool,
}

impl From<Mode> for Decide {
    fn from(mode: Mode) -> Decide {
        Decide {
            mode,
            combination: Combination::Auto,
            exhaustive_limit: EXHAUSTIVE_LIMIT,
            pairs: true,
            pair_screen: PAIR_SCREEN_TOP,
            gap_check: false,
        }
    }
}

/// A descent decision compared with the exhaustive optimum (costs of (2.23)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapSample {
    /// Decision instant k.
    pub sample: usize,
    /// Cost of holding every axis's gains.
    pub hold: f64,
    /// Cost of the descent's choice.
    pub chosen: f64,
    /// Cost of the exhaustive optimum.
    pub exhaustive: f64,
}

/// A descent move: the combination (candidate index per axis) and its cost.
type Move = (Vec<usize>, f64);

/// One decision: chosen candidate index per axis, its cost, combinations
/// evaluated, whether the descent chose it and its sweeps.
struct Decision {
    choice: Vec<usize>,
    cost: f64,
    evaluated: u64,
    by_descent: bool,
    sweeps: usize,
    gap: Option<GapSample>,
}

/// Result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOutcome {
    /// Gain schedules per search axis (same order as the input), one value per sample.
    pub kp: Vec<Vec<f64>>,
    pub kf: Vec<Vec<f64>>,
    pub kg: Vec<Vec<f64>>,
    /// Actual positions per search axis for the chosen schedules.
    pub x: Vec<Vec<f64>>,
    /// Candidate trajectories simulated (per axis) and combinations evaluated.
    pub simulated_candidates: u64,
    pub evaluated_combinations: u64,
    /// Decision instants where holding the current gains already violated a
    /// constraint (the relative rule applied there).
    pub infeasible_hold_instants: usize,
    /// Decision instants (horizons).
    pub decisions: usize,
    /// Σ of the chosen horizon costs.
    pub total_cost: f64,
    /// Decisions taken by the exhaustive product and by the descent.
    pub exhaustive_decisions: usize,
    pub descent_decisions: usize,
    /// Σ of the descent's sweeps over its decisions.
    pub descent_sweeps: usize,
    /// With [`Decide::gap_check`]: each descent decision against the exhaustive optimum.
    pub gap: Vec<GapSample>,
}

/// Relative tolerance for cost ties (ARCHITECTURE.md).
pub const TIE_RTOL: f64 = 1e-9;

/// Absolute tie tolerance per evaluated point: contour errors that differ by
/// less than 1 nm RMS are indistinguishable (on a straight portion every lag
/// along the path gives ε_C ≈ 0, and rounding noise must not pick the gain).
/// Σε² is in mm², so (1e-6 mm)² per point.
pub const TIE_ATOL_PER_POINT: f64 = 1e-12;

/// Most axis-candidate combinations one decision may enumerate. OGA(a3)/(b3)
/// on five axes reach (p0²)⁵ ≈ 3.5e9 combinations per decision: hours of
/// work and a cost vector of tens of GB (it aborted the process with an
/// allocation failure before this limit). Beyond it the search stops with an
/// error that names the way out.
pub const MAX_COMBINATIONS: usize = 20_000_000;

/// Gain offsets of (2.51) with δ of (2.56), n of (2.57) and m of (2.58):
/// `[-m δ, …, 0, …, n δ]`, the most negative clipped to K^k − K^min.
pub fn gain_offsets(k_now: f64, range: [f64; 2], grid: Grid) -> Vec<f64> {
    let [kmin, kmax] = range;
    let width = kmax - kmin;
    if width <= 0.0 {
        return vec![0.0];
    }
    let p0 = grid.p0;
    let delta = grid.t0 * width / (p0 - 1) as f64;
    // n = floor((p0−1)(K^max − K^k)/(K^max − K^min)); a tiny slack keeps
    // K^k = K^max − δ from flooring to n − 1 by rounding.
    let n_real = (p0 - 1) as f64 * (kmax - k_now) / width;
    let n = ((n_real + 1e-9).floor().max(0.0) as usize).min(p0 - 1);
    let m = p0 - 1 - n;
    let mut out = Vec::with_capacity(p0);
    // (2.58): when mδ overshoots K^k − K^min the lowest offsets are clipped to it.
    for j in 0..m {
        out.push((-((m - j) as f64) * delta).max(kmin - k_now));
    }
    out.push(0.0);
    for j in 1..=n {
        out.push((j as f64 * delta).min(kmax - k_now));
    }
    // Clipping can create duplicates next to the range ends: keep each value once.
    out.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    out
}

/// The OGA(a) gain template (2.46)–(2.49) over a horizon of `len` samples:
/// a half-sine from K^k to K^k + H over l1 = k_l·N samples, then constant.
pub fn gain_template(k_now: f64, h: f64, len: usize, k_l: f64) -> Vec<f64> {
    let l1 = ((k_l * len as f64).round() as usize).clamp(1, len);
    let mut out = Vec::with_capacity(len);
    for i in 0..l1 {
        let ts = if l1 == 1 {
            1.5 * std::f64::consts::PI
        } else {
            0.5 * std::f64::consts::PI + std::f64::consts::PI * i as f64 / (l1 - 1) as f64
        };
        out.push(-0.5 * h * ts.sin() + 0.5 * h + k_now);
    }
    let last = k_now + h;
    out.resize(len, last);
    out
}

/// A candidate of one axis: the gain sequence of the horizon, and the
/// |change| used for ties and the λ term.
#[derive(Debug, Clone)]
struct Candidate {
    gains: Vec<Gains>,
    /// Σ over the horizon of squared instant changes, K^P (or K^global) and K^F (2.14)–(2.15).
    dk2_p: f64,
    dk2_f: f64,
    /// Size of the change from the current gains, for tie-breaking.
    change: f64,
    /// True for the candidate that holds the current gains.
    hold: bool,
    /// Signed grid steps of the K^P, K^F, K^global offsets from holding (−m..n
    /// of (2.51)): the same steps on every axis form the descent's seeds.
    steps: [i32; 3],
}

fn squared_steps(prev: f64, seq: impl Iterator<Item = f64>) -> f64 {
    let mut p = prev;
    let mut s = 0.0;
    for v in seq {
        s += (v - p) * (v - p);
        p = v;
    }
    s
}

/// Per-axis candidate sets for one decision.
fn candidates(ax: &SearchAxis, now: Gains, len: usize, grid: Grid, template: Option<f64>) -> Vec<Candidate> {
    let seq = |k_now: f64, off: f64| -> Vec<f64> {
        match template {
            Some(k_l) => gain_template(k_now, off, len, k_l),
            None => vec![k_now + off; len],
        }
    };
    let (p_list, f_list, g_list) = match ax.tuned {
        Tuned::None => (vec![0.0], vec![0.0], vec![0.0]),
        Tuned::Kp => (gain_offsets(now.kp, ax.kp_range, grid), vec![0.0], vec![0.0]),
        Tuned::Kf => (vec![0.0], gain_offsets(now.kf, ax.kf_range, grid), vec![0.0]),
        Tuned::Both => (gain_offsets(now.kp, ax.kp_range, grid), gain_offsets(now.kf, ax.kf_range, grid), vec![0.0]),
        Tuned::Global => (vec![0.0], vec![0.0], gain_offsets(now.kg, ax.kg_range, grid)),
    };
    let zero = |list: &[f64]| list.iter().position(|&o| o == 0.0).expect("the offsets hold 0") as i32;
    let (zp, zf, zg) = (zero(&p_list), zero(&f_list), zero(&g_list));
    let mut out = Vec::with_capacity(p_list.len() * f_list.len() * g_list.len());
    for (ip, &dp) in p_list.iter().enumerate() {
        for (jf, &df) in f_list.iter().enumerate() {
            for (lg, &dg) in g_list.iter().enumerate() {
                let kp = seq(now.kp, dp);
                let kf = seq(now.kf, df);
                let kg = seq(now.kg, dg);
                let gains: Vec<Gains> = (0..len).map(|i| Gains { kp: kp[i], kf: kf[i], kg: kg[i] }).collect();
                out.push(Candidate {
                    dk2_p: squared_steps(now.kp, kp.iter().copied()) + squared_steps(now.kg, kg.iter().copied()),
                    dk2_f: squared_steps(now.kf, kf.iter().copied()),
                    change: dp.abs() + df.abs() + dg.abs(),
                    hold: dp == 0.0 && df == 0.0 && dg == 0.0,
                    steps: [ip as i32 - zp, jf as i32 - zf, lg as i32 - zg],
                    gains,
                });
            }
        }
    }
    out
}

/// One axis's simulated candidates at a decision.
struct AxisTrials {
    cands: Vec<Candidate>,
    /// positions[c][i] = x_{k+1+i} of candidate c.
    positions: Vec<Vec<f64>>,
    /// Rotary axes: (sin, cos) of the admissible candidates' positions
    /// (`kinematics::joint_sin_cos`), else empty.
    sin_cos: Vec<Vec<(f64, f64)>>,
    admissible: Vec<usize>,
    hold_infeasible: bool,
}

struct Runner<'a, C: HorizonCost, L: AxisLoop> {
    te: f64,
    x_ref: &'a [Vec<f64>],
    /// Setpoints of the five joints (mm, deg), for axes that are not simulated.
    joints_ref: &'a [[f64; 5]],
    axes: &'a [SearchAxis],
    loops: &'a [L],
    limits: Vec<AxisLimits>,
    cost: &'a C,
    decide: Decide,
    /// (sin, cos) of the rotary setpoints [T, C] per sample.
    ref_sin_cos: Vec<[(f64, f64); 2]>,
}

impl<C: HorizonCost, L: AxisLoop> Runner<'_, C, L> {
    /// Candidate horizon of axis `a` from the snapshot `st` at instant k: the
    /// positions x_{k+1}.., each followed by `stop(x, current statistics of its
    /// interval)`; the first `true` ends it there (then `false` is returned with
    /// the positions so far).
    fn simulate_until(
        &self,
        a: usize,
        st: &L::State,
        k: usize,
        gains: &[Gains],
        mut stop: impl FnMut(f64, &CurrentStats) -> bool,
    ) -> (Vec<f64>, bool) {
        let mut s = *st;
        let mut pos = Vec::with_capacity(gains.len());
        for (i, &g) in gains.iter().enumerate() {
            let mut stats = CurrentStats::default();
            self.loops[a].step(&mut s, &self.x_ref[a], k + i, g, &mut stats);
            let x = L::position(&s);
            pos.push(x);
            if stop(x, &stats) {
                return (pos, false);
            }
        }
        (pos, true)
    }

    /// The candidate horizon of [`Runner::simulate_until`] in full.
    fn simulate(&self, a: usize, st: &L::State, k: usize, gains: &[Gains]) -> Vec<f64> {
        self.simulate_until(a, st, k, gains, |_, _| false).0
    }

    /// The hold candidate is simulated first: its utilisation sets the
    /// admissible bounds, and every other candidate's simulation stops at its
    /// first sample beyond them. The running worst only grows, so the verdicts
    /// are those of whole-horizon simulations, and an admissible candidate is
    /// simulated in full, its positions bit for bit the same (an inadmissible
    /// one keeps the positions up to its stop; no combination reads them).
    fn trials(&self, a: usize, st: &L::State, hist: [f64; 3], k: usize, cands: Vec<Candidate>) -> AxisTrials {
        let lim = &self.limits[a];
        let hold = cands.iter().position(|c| c.hold).expect("the hold candidate is always present");
        let mut hold_run = RunningUtilisation::new(lim, self.te, hist);
        let (hold_pos, _) = self.simulate_until(a, st, k, &cands[hold].gains, |x, s| {
            hold_run.push(x, s);
            false
        });
        let hold_util = hold_run.u;
        let bounds = admissible_bounds(&hold_util, TIE_RTOL);
        let sims: Vec<(Vec<f64>, bool)> = cands
            .par_iter()
            .enumerate()
            .map(|(c, cand)| {
                if c == hold {
                    return (Vec::new(), true);
                }
                let mut run = RunningUtilisation::new(lim, self.te, hist);
                self.simulate_until(a, st, k, &cand.gains, |x, s| {
                    run.push(x, s);
                    !admissible_below(&run.u, &bounds)
                })
            })
            .collect();
        let admissible_idx: Vec<usize> = (0..cands.len()).filter(|&c| sims[c].1).collect();
        let mut positions: Vec<Vec<f64>> = sims.into_iter().map(|(p, _)| p).collect();
        positions[hold] = hold_pos;
        let mut sin_cos = vec![Vec::new(); cands.len()];
        if self.axes[a].axis.index() >= 3 {
            for &c in &admissible_idx {
                sin_cos[c] = positions[c].iter().map(|&x| joint_sin_cos(x)).collect();
            }
        }
        AxisTrials { cands, positions, sin_cos, admissible: admissible_idx, hold_infeasible: !hold_util.feasible() }
    }

    /// Joint points of a combination over the horizon.
    fn joints(&self, k: usize, len: usize, pos: &[&[f64]]) -> Vec<[f64; 5]> {
        (0..len)
            .map(|i| {
                let mut q = self.joints_ref[k + 1 + i];
                for (a, ax) in self.axes.iter().enumerate() {
                    q[ax.axis.index()] = pos[a][i];
                }
                q
            })
            .collect()
    }

    /// Cost of one combination (candidate index per axis) and its total gain
    /// change; the contour part may stop early above `limit` (then any value > limit).
    #[allow(clippy::too_many_arguments)]
    fn eval(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
        idx: &[usize],
        limit: f64,
    ) -> (f64, f64) {
        let mut lam = 0.0;
        let mut change = 0.0;
        for (a, &c) in idx.iter().enumerate() {
            let cand = &trials[a].cands[c];
            lam += self.axes[a].lambda_p * cand.dk2_p + self.axes[a].lambda_f * cand.dk2_f;
            change += cand.change;
        }
        let contour = match self.decide.mode {
            // The points are assembled as the cost reads them (no buffers per
            // combination: most stop early), the sines from the candidates'.
            Mode::Separable => self.cost.cost_bounded_points(
                cstate,
                len,
                |i| {
                    let mut q = self.joints_ref[k + 1 + i];
                    let mut sc = self.ref_sin_cos[k + 1 + i];
                    for (a, ax) in self.axes.iter().enumerate() {
                        let (j, c) = (ax.axis.index(), idx[a]);
                        q[j] = trials[a].positions[c][i];
                        if j >= 3 {
                            sc[j - 3] = trials[a].sin_cos[c][i];
                        }
                    }
                    (q, sc)
                },
                limit - lam,
            ),
            Mode::BruteForce => {
                // Simulate every axis of this combination afresh.
                let owned: Vec<Vec<f64>> = idx
                    .iter()
                    .enumerate()
                    .map(|(a, &c)| self.simulate(a, &states[a], k, &trials[a].cands[c].gains))
                    .collect();
                let pos: Vec<&[f64]> = owned.iter().map(|v| v.as_slice()).collect();
                self.cost.cost_bounded(cstate, &self.joints(k, len, &pos), limit - lam)
            }
        };
        (lam + contour, change)
    }

    /// The combination that holds every axis's gains (always admissible).
    fn hold_combination(trials: &[AxisTrials]) -> Vec<usize> {
        trials
            .iter()
            .map(|t| {
                let h = t.admissible.iter().position(|&c| t.cands[c].hold).expect("holding is always admissible");
                t.admissible[h]
            })
            .collect()
    }

    /// Chooses the combination of a decision by the configured method.
    fn decide(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
    ) -> Result<Decision> {
        let sizes: Vec<usize> = trials.iter().map(|t| t.admissible.len()).collect();
        let total = sizes.iter().try_fold(1usize, |acc, &s| acc.checked_mul(s));
        let exhaustive = match self.decide.combination {
            Combination::Exhaustive => true,
            Combination::Descent => false,
            Combination::Auto => total.is_some_and(|t| t <= self.decide.exhaustive_limit),
        };
        if exhaustive {
            let (choice, cost, evaluated) = self.exhaustive(k, len, states, trials, cstate, &sizes)?;
            return Ok(Decision { choice, cost, evaluated, by_descent: false, sweeps: 0, gap: None });
        }
        let (choice, cost, hold, evaluated, sweeps) = self.descent(k, len, states, trials, cstate);
        let gap = match total {
            Some(t) if self.decide.gap_check && t <= MAX_COMBINATIONS => {
                let (_, best, _) = self.exhaustive(k, len, states, trials, cstate, &sizes)?;
                Some(GapSample { sample: k, hold, chosen: cost, exhaustive: best })
            }
            _ => None,
        };
        Ok(Decision { choice, cost, evaluated, by_descent: true, sweeps, gap })
    }

    /// Every combination of the admissible candidates; returns the chosen
    /// candidate index per axis, its cost and the combinations evaluated.
    fn exhaustive(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
        sizes: &[usize],
    ) -> Result<(Vec<usize>, f64, u64)> {
        let total = sizes.iter().try_fold(1usize, |acc, &s| acc.checked_mul(s)).filter(|&t| t <= MAX_COMBINATIONS).ok_or_else(|| {
            OgaError::input(
                "axes",
                format!(
                    "decision at sample {k}: {} combinations of the axes' admissible candidates {sizes:?} exceed {MAX_COMBINATIONS}; \
                     tune fewer axes at once (`axes=`), one gain per axis (gains=\"kp\" or \"kf\"), a smaller p0, \
                     or the scalable combination (combination=\"auto\" or \"descent\")",
                    sizes.iter().map(|&s| s as f64).product::<f64>()
                ),
            )
        })?;
        let decode = |mut flat: usize| -> Vec<usize> {
            let mut idx = vec![0; sizes.len()];
            for a in (0..sizes.len()).rev() {
                idx[a] = trials[a].admissible[flat % sizes[a]];
                flat /= sizes[a];
            }
            idx
        };
        // Bound from the combination that holds every axis's gains, then
        // prune: a combination is abandoned once its partial cost exceeds the
        // best complete cost by more than twice the tie tolerance, so no
        // combination within the tolerance of the optimum is ever pruned and
        // the choice below is exactly that of the full enumeration.
        let (hold_cost, _) = self.eval(k, len, states, trials, cstate, &Self::hold_combination(trials), f64::INFINITY);
        let best_bits = AtomicU64::new(hold_cost.max(0.0).to_bits());
        let slack = 1.0 + 2.0 * TIE_RTOL;
        let atol = TIE_ATOL_PER_POINT * len as f64;
        let costs: Vec<(f64, f64)> = (0..total)
            .into_par_iter()
            .map(|flat| {
                let bound = f64::from_bits(best_bits.load(AtomicOrdering::Relaxed));
                let limit = bound * slack + 2.0 * atol + f64::MIN_POSITIVE;
                let (j, change) = self.eval(k, len, states, trials, cstate, &decode(flat), limit);
                if j > limit {
                    return (f64::INFINITY, change);
                }
                best_bits.fetch_min(j.max(0.0).to_bits(), AtomicOrdering::Relaxed);
                (j, change)
            })
            .collect();
        let best = choose(&costs, atol);
        Ok((decode(best), costs[best].0, total as u64))
    }

    /// Block-coordinate descent over the axes. Seeds: the hold combination
    /// and the "uniform" combinations where every axis takes the same signed
    /// grid steps (2.51) (the axes' errors couple through ε_C, and a common
    /// change of lag keeps them matched); the best seed is the start. Then
    /// blocks of one axis (all its admissible candidates with the other axes
    /// fixed) and, once those change nothing, blocks of two axes (their
    /// product), each moving to its best combination when that is better than
    /// the current cost beyond the tie tolerance, until nothing changes. The
    /// cost never rises from holding, so the result is never worse than
    /// holding. Returns the choice, its cost, the hold cost, the combinations
    /// evaluated and the sweeps.
    fn descent(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
    ) -> (Vec<usize>, f64, f64, u64, usize) {
        let na = trials.len();
        let atol = TIE_ATOL_PER_POINT * len as f64;
        let hold_idx = Self::hold_combination(trials);
        let (hold, _) = self.eval(k, len, states, trials, cstate, &hold_idx, f64::INFINITY);
        let mut evaluated = 1u64;
        // Seeds: one per signed step pattern present on some axis; an axis
        // without that pattern among its admissible candidates holds.
        let mut patterns: Vec<[i32; 3]> =
            trials.iter().flat_map(|t| t.admissible.iter().map(move |&c| t.cands[c].steps)).collect();
        patterns.sort_unstable();
        patterns.dedup();
        patterns.retain(|p| *p != [0, 0, 0]);
        let seeds: Vec<Vec<usize>> = patterns
            .iter()
            .map(|p| {
                trials
                    .iter()
                    .zip(&hold_idx)
                    .map(|(t, &h)| t.admissible.iter().copied().find(|&c| t.cands[c].steps == *p).unwrap_or(h))
                    .collect()
            })
            .collect();
        let seed_costs: Vec<(f64, f64)> =
            seeds.par_iter().map(|idx| self.eval(k, len, states, trials, cstate, idx, f64::INFINITY)).collect();
        evaluated += seeds.len() as u64;
        let mut cur = hold_idx;
        let mut j = hold;
        if let Some(b) = (!seed_costs.is_empty()).then(|| choose(&seed_costs, atol)) {
            if seed_costs[b].0 < j - (TIE_RTOL * j.abs() + atol) {
                cur = seeds[b].clone();
                j = seed_costs[b].0;
            }
        }
        let pairs: Vec<(usize, usize)> =
            if self.decide.pairs { (0..na).flat_map(|a| (a + 1..na).map(move |b| (a, b))).collect() } else { vec![] };
        let mut sweeps = 0;
        loop {
            sweeps += 1;
            let mut changed = false;
            for a in 0..na {
                let block: Vec<Vec<usize>> = trials[a]
                    .admissible
                    .iter()
                    .map(|&c| {
                        let mut idx = cur.clone();
                        idx[a] = c;
                        idx
                    })
                    .collect();
                if let Some((idx, v, n)) = self.best_move(k, len, states, trials, cstate, &cur, j, &block) {
                    cur = idx;
                    j = v;
                    changed = true;
                    evaluated += n;
                } else {
                    evaluated += block.len().saturating_sub(1) as u64;
                }
            }
            if !changed && !pairs.is_empty() && self.decide.pair_screen > 0 {
                // Two-axis moves only once the one-axis blocks are at a fixed point.
                match self.screened_pairs(k, len, states, trials, cstate, &cur, j) {
                    Some((moved, n)) => {
                        evaluated += n;
                        if let Some((idx, v)) = moved {
                            cur = idx;
                            j = v;
                            changed = true;
                        }
                    }
                    None => {
                        changed =
                            self.pair_blocks(k, len, states, trials, cstate, &pairs, &mut cur, &mut j, &mut evaluated)
                    }
                }
            } else if !changed {
                changed = self.pair_blocks(k, len, states, trials, cstate, &pairs, &mut cur, &mut j, &mut evaluated);
            }
            if !changed || sweeps >= MAX_DESCENT_SWEEPS {
                break;
            }
        }
        (cur, j, hold, evaluated, sweeps)
    }

    /// Every two-axis block (their product) in turn, moving to its best
    /// combination when that improves; true when some block moved.
    #[allow(clippy::too_many_arguments)]
    fn pair_blocks(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
        pairs: &[(usize, usize)],
        cur: &mut Vec<usize>,
        j: &mut f64,
        evaluated: &mut u64,
    ) -> bool {
        let mut changed = false;
        for &(a, b) in pairs {
            let block: Vec<Vec<usize>> = trials[a]
                .admissible
                .iter()
                .flat_map(|&ca| {
                    let cur = &*cur;
                    trials[b].admissible.iter().map(move |&cb| {
                        let mut idx = cur.clone();
                        idx[a] = ca;
                        idx[b] = cb;
                        idx
                    })
                })
                .collect();
            if let Some((idx, v, n)) = self.best_move(k, len, states, trials, cstate, cur, *j, &block) {
                *cur = idx;
                *j = v;
                changed = true;
                *evaluated += n;
            } else {
                *evaluated += block.len().saturating_sub(1) as u64;
            }
        }
        changed
    }

    /// The pair phase by the linearised screen: the per-point errors of the
    /// current combination and of every single-axis move give the estimate of
    /// every two-axis move (`linear_screen::Screen::best_pairs`, plus the λ
    /// terms); the [`Decide::pair_screen`] best-rated are evaluated exactly and
    /// the best taken when it improves beyond the tie tolerance. `None` when
    /// the cost gives no per-point errors; else the move (if any) and the
    /// evaluations.
    #[allow(clippy::too_many_arguments)]
    fn screened_pairs(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
        cur: &[usize],
        j: f64,
    ) -> Option<(Option<Move>, u64)> {
        let base = self.errors(k, len, states, trials, cstate, cur)?;
        let singles: Vec<(usize, usize)> =
            trials.iter().enumerate().flat_map(|(a, t)| t.admissible.iter().map(move |&c| (a, c))).collect();
        let errors: Vec<Option<Vec<f64>>> = singles
            .par_iter()
            .map(|&(a, c)| {
                if c == cur[a] {
                    return None;
                }
                let mut idx = cur.to_vec();
                idx[a] = c;
                self.errors(k, len, states, trials, cstate, &idx)
            })
            .collect();
        let mut evaluated = 1 + errors.iter().filter(|e| e.is_some()).count() as u64;
        let mut deltas: Vec<Vec<Vec<f64>>> = trials.iter().map(|t| Vec::with_capacity(t.admissible.len())).collect();
        let mut extra: Vec<Vec<f64>> = trials.iter().map(|t| Vec::with_capacity(t.admissible.len())).collect();
        let mut base_pick = vec![0; trials.len()];
        for (&(a, c), e) in singles.iter().zip(&errors) {
            if c == cur[a] {
                base_pick[a] = deltas[a].len();
            }
            let cand = &trials[a].cands[c];
            extra[a].push(self.axes[a].lambda_p * cand.dk2_p + self.axes[a].lambda_f * cand.dk2_f);
            deltas[a].push(match e {
                Some(e) => e.iter().zip(&base).map(|(x, b)| x - b).collect(),
                None => vec![0.0; base.len()],
            });
        }
        let weights = vec![1.0; base.len()];
        let screen = crate::linear_screen::Screen::with_unary(&base, &weights, &deltas, &extra);
        let block: Vec<Vec<usize>> = screen
            .best_pairs(&base_pick, self.decide.pair_screen)
            .into_iter()
            .map(|r| r.pick.iter().enumerate().map(|(a, &p)| trials[a].admissible[p]).collect())
            .collect();
        let mut with_cur = vec![cur.to_vec()];
        with_cur.extend(block);
        let moved = self.best_move(k, len, states, trials, cstate, cur, j, &with_cur).map(|(idx, v, n)| {
            evaluated += n;
            (idx, v)
        });
        if moved.is_none() {
            evaluated += with_cur.len() as u64 - 1;
        }
        Some((moved, evaluated))
    }

    /// Per-point errors of one combination (Separable mode: the simulated
    /// candidates; BruteForce: simulated afresh), `None` without that form.
    fn errors(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
        idx: &[usize],
    ) -> Option<Vec<f64>> {
        let owned: Vec<Vec<f64>>;
        let pos: Vec<&[f64]> = match self.decide.mode {
            Mode::Separable => idx.iter().enumerate().map(|(a, &c)| trials[a].positions[c].as_slice()).collect(),
            Mode::BruteForce => {
                owned = idx
                    .iter()
                    .enumerate()
                    .map(|(a, &c)| self.simulate(a, &states[a], k, &trials[a].cands[c].gains))
                    .collect();
                owned.iter().map(|v| v.as_slice()).collect()
            }
        };
        self.cost.errors(cstate, &self.joints(k, len, &pos))
    }

    /// The best of the combinations `block` when it is better than the current
    /// cost `j` beyond the tie tolerance (ties: smallest change, then first):
    /// the combination, its cost and the evaluations; `None` when no
    /// combination improves. The current combination is skipped.
    #[allow(clippy::too_many_arguments)]
    fn best_move(
        &self,
        k: usize,
        len: usize,
        states: &[L::State],
        trials: &[AxisTrials],
        cstate: &C::State,
        cur: &[usize],
        j: f64,
        block: &[Vec<usize>],
    ) -> Option<(Vec<usize>, f64, u64)> {
        if block.len() < 2 {
            return None;
        }
        let slack = 1.0 + 2.0 * TIE_RTOL;
        let atol = TIE_ATOL_PER_POINT * len as f64;
        let tol = TIE_RTOL * j.abs() + atol;
        let best_bits = AtomicU64::new(j.max(0.0).to_bits());
        let costs: Vec<(f64, f64)> = block
            .par_iter()
            .map(|idx| {
                if idx.as_slice() == cur {
                    return (f64::INFINITY, 0.0);
                }
                let bound = f64::from_bits(best_bits.load(AtomicOrdering::Relaxed));
                let limit = bound * slack + 2.0 * atol + f64::MIN_POSITIVE;
                let (v, change) = self.eval(k, len, states, trials, cstate, idx, limit);
                // Only strict improvements on the current cost are moves.
                if v > limit || v >= j - tol {
                    return (f64::INFINITY, change);
                }
                best_bits.fetch_min(v.max(0.0).to_bits(), AtomicOrdering::Relaxed);
                (v, change)
            })
            .collect();
        let n = block.len() as u64 - 1;
        if !costs.iter().any(|c| c.0.is_finite()) {
            return None;
        }
        let b = choose(&costs, atol);
        Some((block[b].clone(), costs[b].0, n))
    }
}

/// The deterministic choice (ARCHITECTURE.md): among the entries whose cost is
/// within TIE_RTOL (relative) + `atol` (absolute) of the minimum, the smallest
/// gain change, then the lowest index. Independent of evaluation order and
/// thread count.
pub fn choose(costs: &[(f64, f64)], atol: f64) -> usize {
    let jmin = costs.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
    let tol = TIE_RTOL * jmin.abs() + atol.max(f64::MIN_POSITIVE);
    let mut best = usize::MAX;
    for (i, &(j, ch)) in costs.iter().enumerate() {
        if j - jmin <= tol && (best == usize::MAX || ch < costs[best].1 - 1e-12) {
            best = i;
        }
    }
    best
}

/// Horizon boundaries: OGA(b) decides at every instant with a fixed length;
/// OGA(a) at the boundaries of Algorithm 1.
enum Plan<'a> {
    Receding { n: usize },
    Geometric { starts: &'a [usize], k_l: f64 },
}

fn validate<L: AxisLoop>(
    te: f64,
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[SearchAxis],
    loops: &[L],
    grid: Grid,
) -> Result<usize> {
    if axes.is_empty() {
        return Err(OgaError::input("axes", "no axis to search"));
    }
    if grid.p0 < 2 {
        return Err(OgaError::input("p0", format!("p0 must be >= 2 (2.53), got {}", grid.p0)));
    }
    if !(grid.t0 > 0.0 && grid.t0 <= 1.0) {
        return Err(OgaError::input("t0", format!("T0 must lie in (0, 1] (2.55), got {}", grid.t0)));
    }
    let n = joints_ref.len();
    if x_ref.len() != axes.len() || x_ref.iter().any(|x| x.len() != n) {
        return Err(OgaError::input("setpoints", "every search axis needs one setpoint per sample"));
    }
    if n < 3 {
        return Err(OgaError::input("setpoints", format!("need at least 3 samples, got {n}")));
    }
    if loops.len() != axes.len() || loops.iter().zip(axes).any(|(l, a)| l.axis() != a.axis || l.te() != te) {
        return Err(OgaError::input("axes", "one position loop per search axis, same axis and Te"));
    }
    for (ax, lp) in axes.iter().zip(loops) {
        let p_ffw = lp.has_p_ffw_gains();
        if !p_ffw && !matches!(ax.tuned, Tuned::None | Tuned::Global) {
            return Err(OgaError::input(
                format!("tuned_{}", ax.axis.name()),
                "the RST (GPC) position controller has no K^P or K^F: only the global gain can be tuned (case \"global\", Ch.4 §3.2)",
            ));
        }
        let checked: &[(&str, [f64; 2], f64)] = &[
            ("kp", ax.kp_range, ax.initial.kp),
            ("kf", ax.kf_range, ax.initial.kf),
            ("kglobal", ax.kg_range, ax.initial.kg),
        ];
        // K^P and K^F do not exist in an RST loop: only K^global is checked there.
        for &(name, r, v) in &checked[if p_ffw { 0 } else { 2 }..] {
            let field = format!("{}_{}", name, ax.axis.name());
            if !(r[0].is_finite() && r[1].is_finite()) || r[0] > r[1] {
                return Err(OgaError::input(&field, format!("inconsistent range [{}, {}]", r[0], r[1])));
            }
            if v < r[0] - 1e-12 || v > r[1] + 1e-12 {
                return Err(OgaError::input(
                    &field,
                    format!("initial gain {v} is outside the admissible range [{}, {}]", r[0], r[1]),
                ));
            }
        }
        if !(ax.lambda_p >= 0.0 && ax.lambda_f >= 0.0) {
            return Err(OgaError::input("lambda", "weights must be >= 0"));
        }
    }
    Ok(n)
}

#[allow(clippy::too_many_arguments)]
fn run<C: HorizonCost, L: AxisLoop>(
    machine: &Machine,
    loops: &[L],
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[SearchAxis],
    grid: Grid,
    plan: Plan,
    cost: &C,
    decide: Decide,
) -> Result<SearchOutcome> {
    let te = loops.first().map(|l| l.te()).unwrap_or(0.0);
    let n = validate(te, x_ref, joints_ref, axes, loops, grid)?;
    let limits: Vec<AxisLimits> = axes.iter().map(|a| AxisLimits::of(machine, a.axis)).collect();
    let ref_sin_cos = joints_ref.iter().map(|q| [joint_sin_cos(q[3]), joint_sin_cos(q[4])]).collect();
    let runner = Runner { te, x_ref, joints_ref, axes, loops, limits, cost, decide, ref_sin_cos };
    let na = axes.len();
    let mut states: Vec<L::State> = (0..na).map(|a| loops[a].rest(&x_ref[a])).collect();
    // Gains a loop does not have (K^P, K^F of an RST loop) are carried as 0:
    // never changed, never weighed.
    let mut now: Vec<Gains> = axes
        .iter()
        .zip(loops)
        .map(|(a, l)| if l.has_p_ffw_gains() { a.initial } else { Gains { kp: 0.0, kf: 0.0, kg: a.initial.kg } })
        .collect();
    let mut hist: Vec<[f64; 3]> = (0..na).map(|a| [x_ref[a][0]; 3]).collect();
    let mut sched: Vec<Vec<Gains>> = vec![Vec::with_capacity(n); na];
    let mut xs: Vec<Vec<f64>> = (0..na).map(|a| vec![x_ref[a][0]]).collect();
    let mut cstate = cost.initial();
    let mut out = SearchOutcome {
        kp: vec![],
        kf: vec![],
        kg: vec![],
        x: vec![],
        simulated_candidates: 0,
        evaluated_combinations: 0,
        infeasible_hold_instants: 0,
        decisions: 0,
        total_cost: 0.0,
        exhaustive_decisions: 0,
        descent_decisions: 0,
        descent_sweeps: 0,
        gap: vec![],
    };
    // Gains are decided for instants 0..n−2 (instant n−1 shapes nothing).
    let last = n - 1;
    crate::progress::start(last as u64);
    let mut k = 0usize;
    let mut horizon_index = 0usize;
    while k < last {
        let (len, keep, template) = match &plan {
            Plan::Receding { n: h } => ((*h).min(last - k), 1usize, None),
            Plan::Geometric { starts, k_l } => {
                let end = starts.get(horizon_index + 1).copied().unwrap_or(last).min(last).max(k + 1);
                (end - k, end - k, Some(*k_l))
            }
        };
        // The axes in parallel too: each axis simulates its hold candidate
        // before the others, and one axis's hold then overlaps another's.
        let trials: Vec<AxisTrials> = (0..na)
            .into_par_iter()
            .map(|a| runner.trials(a, &states[a], hist[a], k, candidates(&axes[a], now[a], len, grid, template)))
            .collect();
        out.simulated_candidates += trials.iter().map(|t| t.cands.len() as u64).sum::<u64>();
        if trials.iter().any(|t| t.hold_infeasible) {
            out.infeasible_hold_instants += 1;
        }
        let d = runner.decide(k, len, &states, &trials, &cstate)?;
        out.evaluated_combinations += d.evaluated;
        out.total_cost += d.cost;
        out.decisions += 1;
        if d.by_descent {
            out.descent_decisions += 1;
            out.descent_sweeps += d.sweeps;
        } else {
            out.exhaustive_decisions += 1;
        }
        out.gap.extend(d.gap);
        let choice = d.choice;
        // Apply the kept gains: step each axis through them (bit-identical to
        // the candidate simulation) and move the contour state along.
        for step in 0..keep {
            let mut q = joints_ref[k + 1 + step];
            for a in 0..na {
                let g = trials[a].cands[choice[a]].gains[step];
                let mut stats = CurrentStats::default();
                loops[a].step(&mut states[a], &x_ref[a], k + step, g, &mut stats);
                let x = L::position(&states[a]);
                sched[a].push(g);
                now[a] = g;
                xs[a].push(x);
                hist[a] = [hist[a][1], hist[a][2], x];
                q[axes[a].axis.index()] = x;
            }
            cost.advance(&mut cstate, q);
        }
        k += keep;
        horizon_index += 1;
        crate::progress::advance(keep as u64);
        if crate::progress::cancelled() {
            return Err(OgaError::Cancelled);
        }
    }
    for a in 0..na {
        let lastg = *sched[a].last().unwrap_or(&now[a]);
        sched[a].push(lastg);
        out.kp.push(sched[a].iter().map(|g| g.kp).collect());
        out.kf.push(sched[a].iter().map(|g| g.kf).collect());
        out.kg.push(sched[a].iter().map(|g| g.kg).collect());
    }
    out.x = xs;
    Ok(out)
}

/// The P + FFW loops of the search axes.
fn p_ffw_loops(machine: &Machine, te: f64, axes: &[SearchAxis], options: DriveOptions) -> Result<Vec<AxisDrive>> {
    axes.iter().map(|a| AxisDrive::new(machine, a.axis, te, options)).collect()
}

/// OGA(b) (§2.3.6.2) on the P + FFW loop: receding horizon of `horizon` samples.
#[allow(clippy::too_many_arguments)]
pub fn oga_b<C: HorizonCost>(
    machine: &Machine,
    te: f64,
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[SearchAxis],
    grid: Grid,
    horizon: usize,
    cost: &C,
    options: DriveOptions,
    decide: impl Into<Decide>,
) -> Result<SearchOutcome> {
    let loops = p_ffw_loops(machine, te, axes, options)?;
    oga_b_loops(machine, &loops, x_ref, joints_ref, axes, grid, horizon, cost, decide)
}

/// OGA(b) with any position loop, one per search axis (same order); Te is the loops'.
#[allow(clippy::too_many_arguments)]
pub fn oga_b_loops<C: HorizonCost, L: AxisLoop>(
    machine: &Machine,
    loops: &[L],
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[SearchAxis],
    grid: Grid,
    horizon: usize,
    cost: &C,
    decide: impl Into<Decide>,
) -> Result<SearchOutcome> {
    if horizon == 0 || horizon >= joints_ref.len() {
        return Err(OgaError::input(
            "horizon",
            format!("horizon N = {horizon} must lie in [1, {}) samples", joints_ref.len()),
        ));
    }
    run(machine, loops, x_ref, joints_ref, axes, grid, Plan::Receding { n: horizon }, cost, decide.into())
}

/// OGA(a) (§2.3.6.1) on the P + FFW loop: horizons starting at `starts`
/// (sample indices, first 0, increasing; Algorithm 1), template with k_l of (2.48).
#[allow(clippy::too_many_arguments)]
pub fn oga_a<C: HorizonCost>(
    machine: &Machine,
    te: f64,
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[SearchAxis],
    grid: Grid,
    starts: &[usize],
    k_l: f64,
    cost: &C,
    options: DriveOptions,
    decide: impl Into<Decide>,
) -> Result<SearchOutcome> {
    let loops = p_ffw_loops(machine, te, axes, options)?;
    oga_a_loops(machine, &loops, x_ref, joints_ref, axes, grid, starts, k_l, cost, decide)
}

/// OGA(a) with any position loop, one per search axis (same order); Te is the loops'.
#[allow(clippy::too_many_arguments)]
pub fn oga_a_loops<C: HorizonCost, L: AxisLoop>(
    machine: &Machine,
    loops: &[L],
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    axes: &[SearchAxis],
    grid: Grid,
    starts: &[usize],
    k_l: f64,
    cost: &C,
    decide: impl Into<Decide>,
) -> Result<SearchOutcome> {
    if !(k_l > 0.0 && k_l <= 1.0) {
        return Err(OgaError::input("k_l", format!("k_l must lie in (0, 1] (2.48), got {k_l}")));
    }
    if starts.first() != Some(&0)
        || starts.windows(2).any(|w| w[1] <= w[0])
        || starts.iter().any(|&s| s >= joints_ref.len())
    {
        return Err(OgaError::input(
            "horizons",
            "horizon starts must begin at 0, increase strictly and lie inside the trajectory",
        ));
    }
    run(machine, loops, x_ref, joints_ref, axes, grid, Plan::Geometric { starts, k_l }, cost, decide.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_follow_2_51_to_2_58() {
        // Fig 2.18 (T0 = 1, p0 = 5): K^k = K^min -> [0..4δ]; K^max − δ -> [−3δ..δ]; K^max -> [−4δ..0].
        let r = [1.0, 3.0];
        let g = Grid { p0: 5, t0: 1.0 };
        let d = 0.5;
        let close = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&gain_offsets(1.0, r, g), &[0.0, d, 2.0 * d, 3.0 * d, 4.0 * d]));
        assert!(close(&gain_offsets(3.0 - d, r, g), &[-3.0 * d, -2.0 * d, -d, 0.0, d]));
        assert!(close(&gain_offsets(3.0, r, g), &[-4.0 * d, -3.0 * d, -2.0 * d, -d, 0.0]));
        // T0 = 0.5 (Fig 2.19): half the step; never leaves the range.
        let h = gain_offsets(1.2, r, Grid { p0: 5, t0: 0.5 });
        assert!(h.iter().all(|o| 1.2 + o >= 1.0 - 1e-12 && 1.2 + o <= 3.0 + 1e-12));
        assert!(h.contains(&0.0));
    }

    #[test]
    fn template_2_46_starts_at_k_and_ends_at_k_plus_h() {
        let t = gain_template(1.0, 0.5, 20, 0.3);
        assert!((t[0] - 1.0).abs() < 1e-12);
        assert!((t[5] - 1.5).abs() < 1e-12);
        assert!(t[6..].iter().all(|&v| (v - 1.5).abs() < 1e-12));
        assert!(t.windows(2).all(|w| w[1] >= w[0] - 1e-15));
    }

    /// A toy cost: squared deviation of each axis from its setpoint (a
    /// tracking error) — enough to exercise the search mechanics.
    struct Tracking {
        refs: Vec<[f64; 5]>,
    }
    impl HorizonCost for Tracking {
        type State = usize;
        fn initial(&self) -> usize {
            1
        }
        fn cost(&self, k: &usize, q: &[[f64; 5]]) -> f64 {
            q.iter().enumerate().map(|(i, p)| (0..5).map(|j| (p[j] - self.refs[k + i][j]).powi(2)).sum::<f64>()).sum()
        }
        fn advance(&self, k: &mut usize, _q: [f64; 5]) {
            *k += 1;
        }
    }

    /// A toy case: the machine, the axes' position references, the joint setpoints and the searched axes.
    type Toy = (Machine, Vec<Vec<f64>>, Vec<[f64; 5]>, Vec<SearchAxis>);

    fn toy() -> Toy {
        let m = Machine::mikron_ucp710();
        let n = 60;
        let y: Vec<f64> = (0..n).map(|k| 5.0 * (1.0 - (k as f64 * 0.08).cos())).collect();
        let z: Vec<f64> = (0..n).map(|k| 2.0 * (k as f64 * 0.05).sin()).collect();
        let joints: Vec<[f64; 5]> = (0..n).map(|k| [0.0, y[k], z[k], 0.0, 0.0]).collect();
        let mk = |axis, tuned| SearchAxis {
            axis,
            tuned,
            initial: Gains { kp: 1.2, kf: 0.9, kg: 1.0 },
            kp_range: [0.9, 2.7],
            kf_range: [0.0, 1.08],
            kg_range: [0.5, 1.5],
            lambda_p: 0.0,
            lambda_f: 0.0,
        };
        (m, vec![y, z], joints, vec![mk(AxisId::Y, Tuned::Both), mk(AxisId::Z, Tuned::Both)])
    }

    #[test]
    fn separable_equals_brute_force_oga_b3() {
        let (m, x, j, axes) = toy();
        let cost = Tracking { refs: j.clone() };
        let g = Grid { p0: 3, t0: 0.5 };
        let opts = DriveOptions::default();
        let a = oga_b(&m, 0.006, &x, &j, &axes, g, 8, &cost, opts, Mode::Separable).unwrap();
        let b = oga_b(&m, 0.006, &x, &j, &axes, g, 8, &cost, opts, Mode::BruteForce).unwrap();
        assert_eq!(a.kp, b.kp);
        assert_eq!(a.kf, b.kf);
        assert_eq!(a.x, b.x);
        // The schedule must actually vary (the test would be vacuous otherwise).
        assert!(
            a.kf[0].iter().chain(&a.kp[0]).chain(&a.kf[1]).chain(&a.kp[1]).any(|&v| v != 0.9 && v != 1.2),
            "{:?}",
            a.kp
        );
    }

    #[test]
    fn separable_equals_brute_force_oga_a3() {
        let (m, x, j, axes) = toy();
        let cost = Tracking { refs: j.clone() };
        let g = Grid { p0: 3, t0: 1.0 };
        let starts = [0, 15, 33, 47];
        let opts = DriveOptions::default();
        let a = oga_a(&m, 0.006, &x, &j, &axes, g, &starts, 0.3, &cost, opts, Mode::Separable).unwrap();
        let b = oga_a(&m, 0.006, &x, &j, &axes, g, &starts, 0.3, &cost, opts, Mode::BruteForce).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.decisions, 4);
    }

    #[test]
    fn descent_on_a_separable_cost_is_the_exhaustive_choice_and_never_above_holding() {
        // Tracking is a sum of per-axis terms: one sweep of the block-coordinate
        // descent finds every axis's optimum, so its choice is the product's.
        let (m, x, j, axes) = toy();
        let cost = Tracking { refs: j.clone() };
        let g = Grid { p0: 4, t0: 0.5 };
        let opts = DriveOptions::default();
        let exh = Decide {
            mode: Mode::Separable,
            combination: Combination::Exhaustive,
            exhaustive_limit: 0,
            pairs: true,
            pair_screen: 0,
            gap_check: false,
        };
        // Single-axis blocks only: on two axes a pair block is the whole product.
        let desc = Decide { combination: Combination::Descent, pairs: false, gap_check: true, ..exh };
        let a = oga_b(&m, 0.006, &x, &j, &axes, g, 8, &cost, opts, exh).unwrap();
        let b = oga_b(&m, 0.006, &x, &j, &axes, g, 8, &cost, opts, desc).unwrap();
        assert_eq!((a.exhaustive_decisions, a.descent_decisions), (a.decisions, 0));
        assert_eq!((b.exhaustive_decisions, b.descent_decisions), (0, b.decisions));
        assert_eq!(a.kp, b.kp);
        assert_eq!(a.kf, b.kf);
        assert_eq!(b.gap.len(), b.decisions);
        for s in &b.gap {
            assert!(s.chosen <= s.hold, "{s:?}");
            assert!((s.chosen - s.exhaustive).abs() <= 1e-9 * s.exhaustive + 1e-12 * 8.0, "{s:?}");
        }
        assert!(b.gap.iter().any(|s| s.chosen < s.hold * 0.999), "the descent never moved");
        assert!(b.evaluated_combinations < a.evaluated_combinations);
        // Auto with the limit above the product is the exhaustive search, bit for bit.
        let auto = oga_b(&m, 0.006, &x, &j, &axes, g, 8, &cost, opts, Mode::Separable).unwrap();
        assert_eq!(auto, a);
    }

    #[test]
    fn combination_names_parse_and_unknown_ones_name_the_field() {
        for c in [Combination::Auto, Combination::Exhaustive, Combination::Descent] {
            assert_eq!(c.as_str().parse::<Combination>().unwrap(), c);
        }
        let e = "beam".parse::<Combination>().unwrap_err().to_string();
        assert!(e.contains("combination") && e.contains("beam"), "{e}");
    }

    #[test]
    fn tuned_and_method_names_parse_and_unknown_ones_name_the_field() {
        for t in Tuned::ALL {
            assert_eq!(t.as_str().parse::<Tuned>().unwrap(), t);
        }
        for m in [Method::A, Method::B] {
            assert_eq!(m.as_str().parse::<Method>().unwrap(), m);
        }
        let e = "kg".parse::<Tuned>().unwrap_err().to_string();
        assert!(e.contains("tuned") && e.contains("\"kg\""), "{e}");
        let e = "c".parse::<Method>().unwrap_err().to_string();
        assert!(e.contains("method") && e.contains("\"c\""), "{e}");
    }

    #[test]
    fn schedule_reproduces_positions_in_a_straight_run() {
        use crate::drive::{simulate_axis, AxisInput, Schedule};
        let (m, x, j, axes) = toy();
        let cost = Tracking { refs: j.clone() };
        let r = oga_b(
            &m,
            0.006,
            &x,
            &j,
            &axes,
            Grid { p0: 5, t0: 0.2 },
            10,
            &cost,
            DriveOptions::default(),
            Mode::Separable,
        )
        .unwrap();
        for a in 0..2 {
            let inp = AxisInput {
                axis: axes[a].axis,
                x_ref: &x[a],
                kp: Schedule::PerSample(&r.kp[a]),
                kf: Schedule::PerSample(&r.kf[a]),
                kg: Schedule::PerSample(&r.kg[a]),
            };
            let s = simulate_axis(&m, 0.006, &inp, DriveOptions::default()).unwrap();
            assert_eq!(s.x, r.x[a]);
            assert!(r.kp[a].iter().all(|&v| (0.9..=2.7).contains(&v)));
        }
    }

    /// The RST law (4.11) of Table 4.5 (Y axis, Te = 1 ms).
    fn law_4_11() -> crate::position_controller::RstLaw {
        crate::position_controller::RstLaw::new(
            vec![90.8526, -160.3818, 67.1472, 4.2234],
            vec![1.0, -1.9246, 1.1778, -0.2262],
            vec![
                0.2534, 0.1279, 0.0346, -0.0475, -0.1162, -0.1712, -0.2124, -0.2404, -0.2558, -0.2596, -0.2531,
                -0.2373, -14.2170, 17.4360,
            ],
            -1,
        )
        .unwrap()
    }

    /// [`Toy`]'s parts and the axes' RST loops.
    type ToyRst = (Machine, Vec<Vec<f64>>, Vec<[f64; 5]>, Vec<SearchAxis>, Vec<crate::axis_loop::RstLoop>);

    /// Two RST axes (Y, Z) at Te = 1 ms tuning K^global in [0.9, 1.6] (Table 4.6's range kind).
    fn toy_rst() -> ToyRst {
        let m = Machine::mikron_ucp710();
        let n = 300;
        let y: Vec<f64> = (0..n).map(|k| 2.0 * (1.0 - (k as f64 * 0.012).cos())).collect();
        let z: Vec<f64> = (0..n).map(|k| (k as f64 * 0.009).sin()).collect();
        let joints: Vec<[f64; 5]> = (0..n).map(|k| [0.0, y[k], z[k], 0.0, 0.0]).collect();
        let mk = |axis| SearchAxis {
            axis,
            tuned: Tuned::Global,
            initial: Gains { kp: f64::NAN, kf: f64::NAN, kg: 1.0 },
            kp_range: [f64::NAN; 2],
            kf_range: [f64::NAN; 2],
            kg_range: [0.9, 1.6],
            lambda_p: 0.0,
            lambda_f: 0.0,
        };
        let loops = [AxisId::Y, AxisId::Z]
            .iter()
            .map(|&a| crate::axis_loop::RstLoop {
                drive: AxisDrive::new(&m, a, 0.001, DriveOptions::default()).unwrap(),
                law: law_4_11(),
            })
            .collect();
        (m, vec![y, z], joints, vec![mk(AxisId::Y), mk(AxisId::Z)], loops)
    }

    #[test]
    fn rst_global_separable_equals_brute_force_oga_b4_and_a4() {
        // ARCHITECTURE.md exactness on the RST loop of Fig 4.15 (Ch.4 §3.2): OGA(b4) and OGA(a4).
        let (m, x, j, axes, loops) = toy_rst();
        let cost = Tracking { refs: j.clone() };
        let g = Grid { p0: 3, t0: 0.5 };
        let a = oga_b_loops(&m, &loops, &x, &j, &axes, g, 8, &cost, Mode::Separable).unwrap();
        let b = oga_b_loops(&m, &loops, &x, &j, &axes, g, 8, &cost, Mode::BruteForce).unwrap();
        assert_eq!(a, b);
        assert!(a.kg.iter().flatten().any(|&v| v != 1.0), "K^global never changed");
        assert!(a.kg.iter().flatten().all(|&v| (0.9..=1.6).contains(&v)));
        let starts = [0, 70, 150, 220];
        let a = oga_a_loops(&m, &loops, &x, &j, &axes, Grid { p0: 4, t0: 1.0 }, &starts, 0.3, &cost, Mode::Separable)
            .unwrap();
        let b = oga_a_loops(&m, &loops, &x, &j, &axes, Grid { p0: 4, t0: 1.0 }, &starts, 0.3, &cost, Mode::BruteForce)
            .unwrap();
        assert_eq!(a, b);
        assert_eq!(a.decisions, 4);
    }

    #[test]
    fn rst_schedule_reproduces_positions_of_simulate_axis_rst() {
        use crate::drive::Schedule;
        use crate::position_controller::{simulate_axis_rst, RstAxisInput};
        let (m, x, j, axes, loops) = toy_rst();
        let cost = Tracking { refs: j.clone() };
        let r = oga_b_loops(&m, &loops, &x, &j, &axes, Grid { p0: 5, t0: 0.3 }, 10, &cost, Mode::Separable).unwrap();
        for a in 0..2 {
            let inp = RstAxisInput {
                axis: axes[a].axis,
                x_ref: &x[a],
                law: &loops[a].law,
                kg: Schedule::PerSample(&r.kg[a]),
            };
            let s = simulate_axis_rst(&m, 0.001, &inp, DriveOptions::default()).unwrap();
            assert_eq!(s.x, r.x[a]);
            // K^P and K^F do not exist in the RST loop: carried as 0.
            assert!(r.kp[a].iter().chain(&r.kf[a]).all(|&v| v == 0.0));
        }
    }

    #[test]
    fn rst_loop_refuses_kp_kf_tuning() {
        let (m, x, j, mut axes, loops) = toy_rst();
        let cost = Tracking { refs: j.clone() };
        axes[1].tuned = Tuned::Kf;
        let e = oga_b_loops(&m, &loops, &x, &j, &axes, Grid { p0: 3, t0: 0.5 }, 8, &cost, Mode::Separable)
            .unwrap_err()
            .to_string();
        assert!(e.contains("tuned_Z") && e.contains("global"), "{e}");
        axes[1].tuned = Tuned::Global;
        axes[0].kg_range = [1.2, 1.6]; // initial K^global 1 outside
        let e = oga_b_loops(&m, &loops, &x, &j, &axes, Grid { p0: 3, t0: 0.5 }, 8, &cost, Mode::Separable)
            .unwrap_err()
            .to_string();
        assert!(e.contains("kglobal_Y"), "{e}");
    }

    #[test]
    fn bad_configuration_is_rejected() {
        let (m, x, j, axes) = toy();
        let cost = Tracking { refs: j.clone() };
        let o = DriveOptions::default();
        assert!(oga_b(&m, 0.006, &x, &j, &axes, Grid { p0: 1, t0: 0.5 }, 8, &cost, o, Mode::Separable)
            .unwrap_err()
            .to_string()
            .contains("p0"));
        assert!(oga_b(&m, 0.006, &x, &j, &axes, Grid { p0: 3, t0: 1.5 }, 8, &cost, o, Mode::Separable)
            .unwrap_err()
            .to_string()
            .contains("T0"));
        assert!(oga_b(&m, 0.006, &x, &j, &axes, Grid { p0: 3, t0: 0.5 }, 100, &cost, o, Mode::Separable)
            .unwrap_err()
            .to_string()
            .contains("horizon"));
        let mut bad = axes.clone();
        bad[0].initial.kp = 5.0;
        assert!(oga_b(&m, 0.006, &x, &j, &bad, Grid { p0: 3, t0: 0.5 }, 8, &cost, o, Mode::Separable)
            .unwrap_err()
            .to_string()
            .contains("outside"));
    }
}
