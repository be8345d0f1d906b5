//! Whole-trajectory gain-schedule optimisation (beyond the thesis: its
//! Conclusions ask for "other techniques of optimization"; issue 8).
//!
//! Each tuned gain of each axis is its warm-start schedule plus a smooth
//! piecewise-constant offset defined by knots ([`knots`]). The knot offsets
//! minimise a whole-trajectory metric — mean |ε_C| (3.4) or mean ε_C² — plus
//! an optional smoothness weight, under the per-sample relative rule of
//! [`rule`] as a hard constraint (inadmissible moves are rejected).
//!
//! Knots: `knots` at equal arc length (or time) per gain, plus, with
//! `reversal_knots` > 0, a cluster of closely spaced knots at every velocity
//! reversal of the axis's setpoints. On the thesis-like part most of the
//! fixed-gain error is the stick–slip spike after the Z reversals (Table A.1
//! friction); it yields only to a gain pulse a few samples long right after
//! the reversal, which equal-arc knots with smooth transitions cannot express.
//!
//! Search: a deterministic coordinate pattern search (Gauss–Seidel) with one
//! step size per knot, see [`Run::level`]: knots are visited in strided time
//! order, four per parallel round; an improving admissible move is applied at
//! once and checked exactly; a knot with no improving move halves its step.
//! When every step is below `min_step`, the knot intervals with the largest
//! error are split (`refine` levels; the new knots reproduce the schedule
//! exactly) and the search continues with a smaller step. Stop at the last
//! level or at the evaluation budget.
//!
//! One trial re-simulates only the moved axis, from its stored state at the
//! knot, until its state is bit-identical to the stored one again (the drive
//! memory, measured and reported), and recomputes only the contour terms of
//! that window: the result is exactly that of a full re-simulation. Accepted
//! moves are written into the stored trajectories the same way, and the
//! metric is re-summed in sample order, so the reported metric is bit for bit
//! that of a full evaluation. The result never exceeds the warm start's
//! metric: only strict improvements are accepted, each checked exactly.
//!
//! Determinism: trial results do not depend on the scratch buffers or the
//! thread that computed them, the rounds have a fixed size (not the thread
//! count), and every decision is taken sequentially in a fixed order, so 1
//! and N threads give bit-identical results.

pub mod knots;
pub mod rule;
pub mod track;

use rayon::prelude::*;

use crate::constraints::AxisLimits;
use crate::drive::{AxisDrive, CurrentStats, DriveOptions, Gains};
use crate::errors::{OgaError, Result};
use crate::machine::Machine;
use crate::oga::{SearchAxis, Tuned};

pub use knots::expand;
pub use rule::Rule;
use track::{AxisTrack, TermTrack, TrackWindow, WindowEnd};
pub use track::{SampleMetric, Term};

/// Where the initial knots go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// Equal arc-length intervals of the path.
    Arc,
    /// Equal time (sample) intervals.
    Time,
}

impl Placement {
    pub fn as_str(self) -> &'static str {
        match self {
            Placement::Arc => "arc",
            Placement::Time => "time",
        }
    }
}

impl std::str::FromStr for Placement {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Placement> {
        [Placement::Arc, Placement::Time]
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| OgaError::input("placement", format!("must be \"arc\" or \"time\", got {s:?}")))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimiseConfig {
    /// Initial knots per gain (≥ 1).
    pub knots: usize,
    pub placement: Placement,
    /// Raised-cosine transition into a knot's value, samples (capped by the
    /// knot spacing, see [`knots`]).
    pub transition: usize,
    /// Extra knots per velocity reversal of the axis (0 = none), every
    /// `reversal_spacing` samples from two spacings before the reversal:
    /// stick–slip needs a short gain pulse right after it.
    pub reversal_knots: usize,
    pub reversal_spacing: usize,
    /// Initial step as a fraction of the admissible range width.
    pub step: f64,
    /// A knot is converged when its step falls below this fraction of the width.
    pub min_step: f64,
    /// Maximum number of trial evaluations.
    pub max_evaluations: usize,
    /// Refinement levels after the first convergence (0 = none).
    pub refine: usize,
    /// Fraction of each gain's knot intervals split per level (those with
    /// the largest Σ of metric terms), in (0, 1].
    pub refine_fraction: f64,
    /// No refined interval shorter than this many samples; also caps the knot
    /// count of later stages at n / min_gap.
    pub min_gap: usize,
    /// Knot layouts run one after the other (1 = one layout). Stage L > 0
    /// starts from the schedule stage L−1 ended with, with fresh knots
    /// (`knots`·2^L, at most n / `min_gap`) at zero offset; the rule's
    /// allowance stays the one of the warm start (a later stage can never
    /// admit more than the first). Coarse knots move long stretches of the
    /// schedule at once; finer ones then shape the events (reversals,
    /// start-up) without the coarse search's local minima.
    pub stages: usize,
    /// Initial step of level L is `step · level_step^L`.
    pub level_step: f64,
    /// Convergence threshold of every stage but the last, as `min_step`
    /// (0: `min_step`). A coarser threshold there hands the budget to the
    /// last stage's finest knots, which start from the earlier stages'
    /// result anyway.
    pub early_min_step: f64,
    /// Initial step of stage L is `step · stage_step^L` (times `level_step^l`
    /// at its refinement level l): a later stage starts close to the optimum.
    pub stage_step: f64,
    /// Factor on a knot's step after an accepted move (1 = keep the step;
    /// 2 = the classic expanding pattern search), capped by the level's step.
    pub expand: f64,
    /// Screening tolerance of the trials (state units: mm or deg, rad/s, A,
    /// V). 0: every trial re-simulates until the drive state is bit-identical
    /// to the stored one (exact Δ). > 0: a trial stops once the state is
    /// within `screen` of the stored one (median screened window 69 samples at 1e-6 against about 240 to the bitwise rejoin on the thesis-like part);
    /// an accepted move is then applied exactly and re-checked against the
    /// rule and the objective, and undone if either fails, so the result stays
    /// exact and admissible; only the choice of moves is approximate.
    pub screen: f64,
    pub rule: Rule,
    pub term: Term,
    /// Weight of Σ over knots of ((offset_j − offset_{j−1}) / range width)²,
    /// added to the metric (its unit: mm for mean |ε|, mm² for mean ε²).
    pub smooth: f64,
}

impl Default for OptimiseConfig {
    fn default() -> Self {
        // Defaults measured on the thesis-like part at Te = 6 ms (issue 8 note):
        // 100 → 200 → 400 time knots, steps down to 1e-4 of the range, trials
        // screened at 1e-6 (state units).
        OptimiseConfig {
            knots: 100,
            placement: Placement::Time,
            transition: 6,
            reversal_knots: 8,
            reversal_spacing: 3,
            step: 0.1,
            min_step: 1e-4,
            max_evaluations: 200_000,
            refine: 0,
            refine_fraction: 1.0,
            min_gap: 2,
            stages: 3,
            level_step: 0.5,
            early_min_step: 3e-3,
            stage_step: 0.5,
            expand: 1.0,
            screen: 1e-6,
            rule: Rule::PerSample { neighbourhood: rule::DEFAULT_NEIGHBOURHOOD },
            term: Term::MeanAbs,
            smooth: 0.0,
        }
    }
}

/// One optimised gain: axis index (into the search axes), which gain
/// (0 = K^P, 1 = K^F, 2 = K^global), its admissible range, knot samples and
/// knot offsets (added to the schedule the stage started from: the warm
/// start for stage 0, the previous stage's result after it; then clipped).
#[derive(Debug, Clone, PartialEq)]
pub struct KnotGain {
    pub stage: usize,
    pub axis: usize,
    pub which: usize,
    pub range: [f64; 2],
    pub samples: Vec<usize>,
    pub values: Vec<f64>,
}

/// Drive memory measured over the trials: samples from the last changed gain
/// until the re-simulated state is bit-identical to the stored one (to within
/// the screen). Trials ended at a rule violation inside their window are not
/// counted: their window stops there.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MemoryStats {
    /// Trials whose state rejoined before the end of the trajectory.
    pub rejoined: usize,
    /// Trials that ran to the end without rejoining.
    pub to_end: usize,
    pub min: usize,
    pub median: usize,
    pub p95: usize,
    pub max: usize,
    pub mean: f64,
    /// Mean samples recomputed per trial (drive window).
    pub mean_window: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OptimiseOutcome {
    pub kp: Vec<Vec<f64>>,
    pub kf: Vec<Vec<f64>>,
    pub kg: Vec<Vec<f64>>,
    pub x: Vec<Vec<f64>>,
    pub gains: Vec<KnotGain>,
    /// Metric of the warm start and of the result (+ smoothness term).
    pub initial_metric: f64,
    pub metric: f64,
    pub evaluations: usize,
    /// Parallel evaluation rounds.
    pub iterations: usize,
    pub accepted: usize,
    /// Trials rejected by the relative rule.
    pub inadmissible: usize,
    /// Rejected trials by the first constraint they violate: v, a, j, I, ΔI.
    pub violated: [usize; 5],
    /// Levels run, over all stages (each stage: 1 + refinements).
    pub levels: usize,
    /// Screened moves undone by the exact re-check (see `OptimiseConfig::screen`).
    pub screen_undone: usize,
    /// Metric after each round that accepted moves.
    pub history: Vec<f64>,
    pub memory: MemoryStats,
}

/// Relative improvement a move must bring (far above the rounding of the
/// incremental sums, ~1e-13 relative, so that an accepted move is a true one).
const IMPROVE_RTOL: f64 = 1e-10;

#[derive(Debug, Clone, Copy)]
struct Move {
    gi: usize,
    j: usize,
    value: f64,
}

#[derive(Debug, Clone, Copy)]
struct Trial {
    /// Change of the objective (metric + smoothness).
    delta: f64,
    admissible: bool,
    /// The constraint that made it inadmissible (see `OptimiseOutcome::violated`).
    violated: u8,
    /// Samples the trial depends on or changes: [lo, hi).
    lo: usize,
    hi: usize,
    /// (samples after the last changed gain until rejoin, drive window length) — None for a no-op.
    memory: Option<(usize, usize, bool)>,
}

#[derive(Default)]
struct Scratch {
    off: Vec<f64>,
    gains: Vec<Gains>,
    x: Vec<f64>,
    stats: Vec<CurrentStats>,
}

/// The gain used at a sample: warm start plus offset, within the admissible range.
#[inline]
fn gain_value(warm: f64, offset: f64, range: [f64; 2]) -> f64 {
    (warm + offset).clamp(range[0], range[1])
}

fn pick(g: Gains, which: usize) -> f64 {
    match which {
        0 => g.kp,
        1 => g.kf,
        _ => g.kg,
    }
}

fn set(g: &mut Gains, which: usize, v: f64) {
    match which {
        0 => g.kp = v,
        1 => g.kf = v,
        _ => g.kg = v,
    }
}

/// Everything a trial reads; the mutable parts change between rounds only.
struct Search<'a, M: SampleMetric> {
    n: usize,
    te: f64,
    cfg: OptimiseConfig,
    metric: &'a M,
    x_ref: &'a [Vec<f64>],
    joints_ref: &'a [[f64; 5]],
    axes: &'a [SearchAxis],
    drives: Vec<AxisDrive>,
    limits: Vec<AxisLimits>,
    /// Allowed per-sample utilisation of each axis (the rule).
    allowed: Vec<Vec<[f64; 5]>>,
    /// Warm-start value of each gain per sample: warm[a][which][k].
    warm: Vec<[Vec<f64>; 3]>,
    gains: Vec<KnotGain>,
    /// Per-knot offset bounds (the offsets beyond which the clamp saturates over the knot's span).
    bounds: Vec<Vec<[f64; 2]>>,
    off: Vec<Vec<f64>>,
    sched: Vec<Vec<Gains>>,
    tracks: Vec<AxisTrack>,
    terms: TermTrack<M::State>,
    penalty: f64,
}

impl<'a, M: SampleMetric> Search<'a, M> {
    fn joint(&self, k: usize, a: usize, xa: f64) -> [f64; 5] {
        let mut q = self.joints_ref[k];
        for (b, ax) in self.axes.iter().enumerate() {
            q[ax.axis.index()] = if b == a { xa } else { self.tracks[b].x[k] };
        }
        q
    }

    fn objective(&self) -> f64 {
        self.terms.total() / self.n as f64 + self.penalty
    }

    fn width(&self, gi: usize) -> f64 {
        let r = self.gains[gi].range;
        r[1] - r[0]
    }

    fn penalty_delta(&self, gi: usize, j: usize, v: f64) -> f64 {
        if self.cfg.smooth == 0.0 {
            return 0.0;
        }
        let vals = &self.gains[gi].values;
        let w = self.width(gi);
        let mut d = 0.0;
        for nb in [j.wrapping_sub(1), j + 1] {
            if let Some(&u) = vals.get(nb) {
                d += ((v - u) / w).powi(2) - ((vals[j] - u) / w).powi(2);
            }
        }
        self.cfg.smooth * d
    }

    /// The new gains of a move over [k_j, end of its offset window); returns
    /// (offset window end, whether any gain changes).
    fn move_gains(&self, mv: &Move, scr: &mut Scratch) -> (usize, bool) {
        let g = &self.gains[mv.gi];
        let a = g.axis;
        let kj = g.samples[mv.j];
        let gend =
            knots::local(&g.samples, &g.values, self.cfg.transition, &self.off[mv.gi], mv.j, mv.value, &mut scr.off);
        scr.gains.clear();
        let mut last_changed = None;
        for (i, &o) in scr.off.iter().enumerate() {
            let k = kj + i;
            let mut gk = self.sched[a][k];
            let v = gain_value(self.warm[a][g.which][k], o, g.range);
            if v.to_bits() != pick(gk, g.which).to_bits() {
                last_changed = Some(i);
            }
            set(&mut gk, g.which, v);
            scr.gains.push(gk);
        }
        // Gains after the last change equal the stored ones: the drive window
        // may start checking for the rejoin there.
        scr.gains.truncate(last_changed.map_or(0, |i| i + 1));
        (gend, last_changed.is_some())
    }

    fn trial(&self, mv: &Move, scr: &mut Scratch) -> Trial {
        let n = self.n;
        let g = &self.gains[mv.gi];
        let a = g.axis;
        let kj = g.samples[mv.j];
        let lo = kj.saturating_sub(3);
        let (gend, changed) = self.move_gains(mv, scr);
        if !changed {
            return Trial { delta: 0.0, admissible: true, violated: 5, lo, hi: gend.max(kj + 1), memory: None };
        }
        let gain_end = kj + scr.gains.len();
        let track = &self.tracks[a];
        let lim = &self.limits[a];
        let allowed = &self.allowed[a];
        let te = self.te;
        // The rule on every sample whose differences (2.30) or currents
        // change, in sample order: inside the window as soon as the sample is
        // simulated (a violation ends the trial there: nothing after it can
        // make the move admissible), then the two samples after the window.
        let mut violated = None;
        let ended = track.window_until(
            &self.drives[a],
            &self.x_ref[a],
            &self.sched[a],
            kj,
            &scr.gains,
            &mut scr.x,
            &mut scr.stats,
            None,
            self.cfg.screen,
            |k, xw, sw| {
                let xa = |i: usize| if i > kj { xw[i - kj - 1] } else { track.x[i] };
                violated = rule::violation(&rule::sample_utilisation(lim, te, xa, &sw[k - kj - 1], k), &allowed[k]);
                violated.is_some()
            },
        );
        let end = match ended {
            WindowEnd::Rejoined(end) => end,
            WindowEnd::Stopped(k) => {
                // Only this axis's samples up to k decide the verdict: the
                // trial depends on nothing after k + 2.
                let c = violated.expect("the window stops at a violation only");
                return Trial {
                    delta: f64::INFINITY,
                    admissible: false,
                    violated: c as u8,
                    lo,
                    hi: (k + 3).min(n).max(gend),
                    memory: None,
                };
            }
        };
        // Samples kj+1..=last were re-simulated; from `end` on they are the stored ones.
        let last = end.min(n - 1);
        let memory = Some((end.saturating_sub(gain_end), end - kj, end < n));
        let xw = &scr.x;
        let xa = |k: usize| if k > kj && k <= last { xw[k - kj - 1] } else { track.x[k] };
        for (k, allow) in allowed.iter().enumerate().take((last + 2).min(n - 1) + 1).skip(last + 1) {
            let u = rule::sample_utilisation(lim, te, xa, &track.stats[k], k);
            if let Some(c) = rule::violation(&u, allow) {
                return Trial {
                    delta: f64::INFINITY,
                    admissible: false,
                    violated: c as u8,
                    lo,
                    hi: (end + 3).min(n).max(gend),
                    memory,
                };
            }
        }
        let (dsum, cend) = self.terms.window(self.metric, self.cfg.term, kj + 1, end, |k| self.joint(k, a, xa(k)));
        let delta = dsum / n as f64 + self.penalty_delta(mv.gi, mv.j, mv.value);
        Trial { delta, admissible: true, violated: 5, lo, hi: cend.max(end + 3).max(gend).min(n), memory }
    }

    /// The first constraint violated by the stored track of axis `a` on
    /// samples `from..=to` (the rule as in `trial`), or None.
    fn violation_on(&self, a: usize, from: usize, to: usize) -> Option<usize> {
        let t = &self.tracks[a];
        let to = to.min(self.n - 1);
        (from.max(1)..=to).find_map(|k| {
            rule::violation(
                &rule::sample_utilisation(&self.limits[a], self.te, |i| t.x[i], &t.stats[k], k),
                &self.allowed[a][k],
            )
        })
    }

    /// Writes an accepted move into the knots, offsets, schedule and tracks;
    /// returns the samples it changed, (axis, first, end) with the trajectory
    /// changed on first+1..end (None: the schedule did not change). `undo`
    /// receives what it overwrote, for [`Search::undo`].
    fn apply(&mut self, mv: &Move, scr: &mut Scratch, undo: &mut Undo<M::State>) -> Option<(usize, usize, usize)> {
        let (gend, changed) = self.move_gains(mv, scr);
        let gi = mv.gi;
        let a = self.gains[gi].axis;
        let kj = self.gains[gi].samples[mv.j];
        undo.gi = gi;
        undo.j = mv.j;
        undo.value = self.gains[gi].values[mv.j];
        undo.penalty = self.penalty;
        undo.kj = kj;
        undo.off.clear();
        undo.off.extend_from_slice(&self.off[gi][kj..gend]);
        undo.changed = changed;
        self.penalty += self.penalty_delta(gi, mv.j, mv.value);
        self.gains[gi].values[mv.j] = mv.value;
        self.off[gi][kj..gend].copy_from_slice(&scr.off[..gend - kj]);
        if !changed {
            return None;
        }
        undo.sched.clear();
        undo.sched.extend_from_slice(&self.sched[a][kj..kj + scr.gains.len()]);
        for (i, gk) in scr.gains.iter().enumerate() {
            self.sched[a][kj + i] = *gk;
        }
        let mut states = Vec::new();
        let end = self.tracks[a].window(
            &self.drives[a],
            &self.x_ref[a],
            &self.sched[a],
            kj,
            &scr.gains,
            &mut scr.x,
            &mut scr.stats,
            Some(&mut states),
            0.0,
        );
        self.tracks[a].splice(kj, &scr.x, &scr.stats, &states, Some(&mut undo.track));
        let metric = self.metric;
        let term = self.cfg.term;
        // Joints after the splice are the stored ones of every axis.
        let axes = self.axes;
        let joints_ref = self.joints_ref;
        let tracks = &self.tracks;
        let joint = |k: usize| {
            let mut q = joints_ref[k];
            for (b, ax) in axes.iter().enumerate() {
                q[ax.axis.index()] = tracks[b].x[k];
            }
            q
        };
        self.terms.apply(metric, term, kj + 1, end, joint, Some(&mut undo.terms));
        Some((a, kj, end))
    }

    /// Takes back the last [`Search::apply`]: every value it overwrote is put
    /// back, and the running sums are re-summed in the same order, so the
    /// state is bit for bit the one before it.
    fn undo(&mut self, undo: &mut Undo<M::State>) {
        let (gi, kj) = (undo.gi, undo.kj);
        let a = self.gains[gi].axis;
        self.penalty = undo.penalty;
        self.gains[gi].values[undo.j] = undo.value;
        self.off[gi][kj..kj + undo.off.len()].copy_from_slice(&undo.off);
        if !undo.changed {
            return;
        }
        self.sched[a][kj..kj + undo.sched.len()].copy_from_slice(&undo.sched);
        let w = std::mem::take(&mut undo.track);
        self.tracks[a].splice(kj, &w.x, &w.stats, &w.states, None);
        undo.track = w;
        self.terms.undo(kj + 1, &undo.terms);
    }

    /// Offset bounds of each knot: beyond them the clamp saturates over the
    /// whole span of the knot, so a move there changes nothing.
    fn knot_bounds(&self, gi: usize) -> Vec<[f64; 2]> {
        let g = &self.gains[gi];
        let w = &self.warm[g.axis][g.which];
        (0..g.samples.len())
            .map(|j| {
                let k0 = g.samples[j];
                let k1 = g.samples.get(j + 1).copied().unwrap_or(self.n);
                let (wmin, wmax) =
                    w[k0..k1].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                [g.range[0] - wmax, g.range[1] - wmin]
            })
            .collect()
    }
}

/// Validates the inputs, places the knots and simulates the warm start.
#[allow(clippy::too_many_arguments)]
fn prepare<'a, M: SampleMetric>(
    machine: &Machine,
    te: f64,
    x_ref: &'a [Vec<f64>],
    joints_ref: &'a [[f64; 5]],
    s: &[f64],
    axes: &'a [SearchAxis],
    warm: &[Vec<Gains>],
    cfg: OptimiseConfig,
    metric: &'a M,
    options: DriveOptions,
) -> Result<Search<'a, M>> {
    let n = joints_ref.len();
    let na = axes.len();
    if na == 0
        || x_ref.len() != na
        || warm.len() != na
        || warm.iter().any(|w| w.len() != n)
        || x_ref.iter().any(|x| x.len() != n)
        || s.len() != n
    {
        return Err(OgaError::input(
            "optimise",
            "one setpoint sequence and one warm-start schedule per axis, of the trajectory length",
        ));
    }
    if n < 3 {
        return Err(OgaError::input("setpoints", format!("need at least 3 samples, got {n}")));
    }
    // Written so that NaN values are rejected too.
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if cfg.knots == 0 || !positive(cfg.step) || !positive(cfg.min_step) {
        return Err(OgaError::input("optimise", "knots must be >= 1 and steps > 0"));
    }
    if cfg.stages == 0 {
        return Err(OgaError::input("stages", "must be >= 1"));
    }
    if cfg.reversal_knots > 0 && cfg.reversal_spacing == 0 {
        return Err(OgaError::input("reversal_spacing", "must be >= 1 sample"));
    }
    if !(cfg.refine_fraction > 0.0 && cfg.refine_fraction <= 1.0) {
        return Err(OgaError::input("refine_fraction", format!("must lie in (0, 1], got {}", cfg.refine_fraction)));
    }
    if !(cfg.level_step > 0.0 && cfg.level_step <= 1.0) {
        return Err(OgaError::input("level_step", format!("must lie in (0, 1], got {}", cfg.level_step)));
    }
    if !(cfg.early_min_step >= 0.0 && cfg.early_min_step.is_finite()) {
        return Err(OgaError::input("early_min_step", format!("must be >= 0, got {}", cfg.early_min_step)));
    }
    if !(cfg.stage_step > 0.0 && cfg.stage_step <= 1.0) {
        return Err(OgaError::input("stage_step", format!("must lie in (0, 1], got {}", cfg.stage_step)));
    }
    if !(cfg.screen >= 0.0 && cfg.screen.is_finite()) {
        return Err(OgaError::input("screen", format!("must be a finite tolerance >= 0, got {}", cfg.screen)));
    }
    if !(cfg.expand >= 1.0 && cfg.expand.is_finite()) {
        return Err(OgaError::input("expand", format!("must be a finite factor >= 1, got {}", cfg.expand)));
    }
    if !(cfg.smooth >= 0.0 && cfg.smooth.is_finite()) {
        return Err(OgaError::input("smooth", format!("must be >= 0, got {}", cfg.smooth)));
    }
    if s.iter().any(|v| !v.is_finite()) || s.windows(2).any(|w| w[1] < w[0]) {
        return Err(OgaError::input("s", "arc length must be finite and non-decreasing"));
    }
    // Knot samples.
    let index: Vec<f64> = (0..n).map(|k| k as f64).collect();
    let base = match cfg.placement {
        Placement::Arc if s[n - 1] > s[0] => s,
        _ => &index[..],
    };
    let samples0 = knots::place(base, cfg.knots);
    let mut gains: Vec<KnotGain> = Vec::new();
    for (a, ax) in axes.iter().enumerate() {
        let which: &[usize] = match ax.tuned {
            Tuned::None => &[],
            Tuned::Kp => &[0],
            Tuned::Kf => &[1],
            Tuned::Both => &[0, 1],
            Tuned::Global => &[2],
        };
        let samples_a = if cfg.reversal_knots > 0 {
            knots::merge(
                &samples0,
                &knots::reversal_clusters(&knots::reversals(&x_ref[a]), cfg.reversal_knots, cfg.reversal_spacing, n),
            )
        } else {
            samples0.clone()
        };
        for &w in which {
            let range = [ax.kp_range, ax.kf_range, ax.kg_range][w];
            let field = format!("{}_{}", ["kp", "kf", "kglobal"][w], ax.axis.name());
            if !(range[0].is_finite() && range[1].is_finite()) || range[0] > range[1] {
                return Err(OgaError::input(&field, format!("inconsistent range [{}, {}]", range[0], range[1])));
            }
            if let Some(k) =
                warm[a].iter().position(|g| !(pick(*g, w) >= range[0] - 1e-12 && pick(*g, w) <= range[1] + 1e-12))
            {
                return Err(OgaError::input_at(
                    &field,
                    k,
                    format!(
                        "warm-start gain {} is outside the admissible range [{}, {}]",
                        pick(warm[a][k], w),
                        range[0],
                        range[1]
                    ),
                ));
            }
            gains.push(KnotGain {
                stage: 0,
                axis: a,
                which: w,
                range,
                samples: samples_a.clone(),
                values: vec![0.0; samples_a.len()],
            });
        }
    }
    for (a, w) in warm.iter().enumerate() {
        if let Some(k) = w.iter().position(|g| {
            !(g.kp.is_finite() && g.kf.is_finite() && g.kg.is_finite() && g.kp >= 0.0 && g.kf >= 0.0 && g.kg >= 0.0)
        }) {
            return Err(OgaError::input_at(
                format!("warm_{}", axes[a].axis.name()),
                k,
                "warm-start gains must be finite and >= 0",
            ));
        }
    }
    let drives: Vec<AxisDrive> =
        axes.iter().map(|ax| AxisDrive::new(machine, ax.axis, te, options)).collect::<Result<_>>()?;
    let limits: Vec<AxisLimits> = axes.iter().map(|ax| AxisLimits::of(machine, ax.axis)).collect();
    let warm_cols: Vec<[Vec<f64>; 3]> =
        warm.iter().map(|w| [0, 1, 2].map(|i| w.iter().map(|g| pick(*g, i)).collect())).collect();
    // The warm start itself, clamped into the ranges (a no-op within 1e-12).
    let sched: Vec<Vec<Gains>> = (0..na)
        .map(|a| {
            let mut s = warm[a].clone();
            for g in gains.iter().filter(|g| g.axis == a) {
                for (k, gk) in s.iter_mut().enumerate() {
                    set(gk, g.which, gain_value(warm_cols[a][g.which][k], 0.0, g.range));
                }
            }
            s
        })
        .collect();
    let tracks: Vec<AxisTrack> =
        (0..na).into_par_iter().map(|a| AxisTrack::simulate(&drives[a], &x_ref[a], &sched[a])).collect();
    let allowed: Vec<Vec<[f64; 5]>> = (0..na)
        .map(|a| {
            let t = &tracks[a];
            let mut u = vec![[0.0; 5]; n];
            for (k, row) in u.iter_mut().enumerate().skip(1) {
                *row = rule::sample_utilisation(&limits[a], te, |i| t.x[i], &t.stats[k], k);
            }
            let kp = &warm_cols[a][0];
            rule::allowed(cfg.rule, &rule::WarmAxis { util: &u, x: &t.x, kp, te })
        })
        .collect();
    let joint0 = |k: usize| {
        let mut q = joints_ref[k];
        for (b, ax) in axes.iter().enumerate() {
            q[ax.axis.index()] = tracks[b].x[k];
        }
        q
    };
    let terms = TermTrack::evaluate(metric, cfg.term, joint0, n);
    let off = gains.iter().map(|_| vec![0.0; n]).collect();
    let mut search = Search {
        n,
        te,
        cfg,
        metric,
        x_ref,
        joints_ref,
        axes,
        drives,
        limits,
        allowed,
        warm: warm_cols,
        gains,
        bounds: vec![],
        off,
        sched,
        tracks,
        terms,
        penalty: 0.0,
    };
    search.bounds = (0..search.gains.len()).map(|gi| search.knot_bounds(gi)).collect();
    Ok(search)
}

/// Optimises the knot offsets of the tuned gains of `axes` (see the module
/// documentation). `x_ref[a]` are the setpoints of search axis a,
/// `joints_ref` all five joints (the untuned axes keep theirs), `s` the arc
/// length per sample (knot placement), `warm[a]` the warm-start gains per sample.
#[allow(clippy::too_many_arguments)]
pub fn optimise<M: SampleMetric>(
    machine: &Machine,
    te: f64,
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    s: &[f64],
    axes: &[SearchAxis],
    warm: &[Vec<Gains>],
    cfg: OptimiseConfig,
    metric: &M,
    options: DriveOptions,
) -> Result<OptimiseOutcome> {
    let mut search = prepare(machine, te, x_ref, joints_ref, s, axes, warm, cfg, metric, options)?;
    let initial_metric = search.objective();
    let mut run = Run { best: initial_metric, history: vec![initial_metric], ..Default::default() };
    crate::progress::start(cfg.max_evaluations as u64);
    let n = joints_ref.len();
    let mut tables: Vec<KnotGain> = Vec::new();
    'stages: for stage in 0..cfg.stages {
        if stage > 0 {
            let knots = cfg.knots.saturating_mul(1 << stage.min(20)).min(n / cfg.min_gap.max(1)).max(1);
            let next_cfg = OptimiseConfig { knots, ..cfg };
            let before = search.terms.total() / n as f64;
            let mut next = prepare(machine, te, x_ref, joints_ref, s, axes, &search.sched, next_cfg, metric, options)?;
            // The rule stays the warm start's; the schedule (and so the
            // objective, by the windowed == full property) is unchanged.
            next.allowed = std::mem::take(&mut search.allowed);
            tables.append(&mut search.gains);
            search = next;
            search.gains.iter_mut().for_each(|g| g.stage = stage);
            // A fresh full evaluation of the same schedule: equal to the
            // incrementally kept sums up to their rounding.
            let after = search.terms.total() / n as f64;
            if (after - before).abs() > 1e-12 * before.abs().max(f64::MIN_POSITIVE) {
                return Err(OgaError::input(
                    "optimise",
                    format!("stage {stage} does not start from the previous result ({after} vs {before})"),
                ));
            }
            // The smoothness penalty is on the current stage's offsets only.
            run.best = search.objective();
        }
        let min_step = if stage + 1 < cfg.stages && cfg.early_min_step > 0.0 {
            cfg.early_min_step.max(cfg.min_step)
        } else {
            cfg.min_step
        };
        let stage_step0 = if stage == 0 { cfg.step } else { cfg.step * cfg.stage_step.powi(stage as i32) };
        for level in 0..=cfg.refine {
            run.levels += 1;
            if level > 0 {
                search.refine();
            }
            if !run.level(&mut search, stage_step0 * cfg.level_step.powi(level as i32), min_step)? {
                break 'stages;
            }
        }
    }
    tables.append(&mut search.gains);
    let memory = run.memory_stats();
    Ok(OptimiseOutcome {
        kp: search.sched.iter().map(|s| s.iter().map(|g| g.kp).collect()).collect(),
        kf: search.sched.iter().map(|s| s.iter().map(|g| g.kf).collect()).collect(),
        kg: search.sched.iter().map(|s| s.iter().map(|g| g.kg).collect()).collect(),
        x: search.tracks.into_iter().map(|t| t.x).collect(),
        gains: tables,
        initial_metric,
        metric: run.best,
        evaluations: run.evaluations,
        iterations: run.iterations,
        accepted: run.accepted,
        inadmissible: run.inadmissible,
        violated: run.violated,
        levels: run.levels,
        screen_undone: run.screen_undone,
        history: run.history,
        memory,
    })
}

/// The pattern search's bookkeeping across levels.
#[derive(Default)]
struct Run {
    best: f64,
    history: Vec<f64>,
    evaluations: usize,
    iterations: usize,
    accepted: usize,
    inadmissible: usize,
    violated: [usize; 5],
    levels: usize,
    /// Screened moves undone because their exact window broke the rule.
    screen_undone: usize,
    memories: Vec<u32>,
    to_end: usize,
    window_sum: f64,
    window_count: usize,
}

/// What one [`Search::apply`] overwrote (see [`Search::undo`]); the buffers
/// are reused from move to move.
struct Undo<S> {
    gi: usize,
    j: usize,
    /// The knot's value before the move.
    value: f64,
    penalty: f64,
    /// The knot's sample.
    kj: usize,
    /// Offsets of the gain from kj on.
    off: Vec<f64>,
    /// Whether the schedule (and so the track and terms) changed.
    changed: bool,
    /// Gains of the axis from kj on.
    sched: Vec<Gains>,
    /// Track samples kj+1.. of the axis.
    track: TrackWindow,
    /// (term k, matching state k + 1) from k = kj + 1 on.
    terms: Vec<(f64, S)>,
}

impl<S> Default for Undo<S> {
    fn default() -> Self {
        Undo {
            gi: 0,
            j: 0,
            value: 0.0,
            penalty: 0.0,
            kj: 0,
            off: Vec::new(),
            changed: false,
            sched: Vec::new(),
            track: TrackWindow::default(),
            terms: Vec::new(),
        }
    }
}

impl<M: SampleMetric> Search<'_, M> {
    /// One refinement: split the knot intervals with the largest Σ of terms
    /// (the error left there), keeping the schedule identical.
    fn refine(&mut self) {
        let n = self.n;
        for gi in 0..self.gains.len() {
            let g = &self.gains[gi];
            let mass: Vec<f64> = (0..g.samples.len())
                .map(|j| {
                    let k1 = g.samples.get(j + 1).copied().unwrap_or(n);
                    self.terms.cum[k1] - self.terms.cum[g.samples[j]]
                })
                .collect();
            let mut order: Vec<usize> = (0..mass.len()).collect();
            order.sort_by(|&p, &q| mass[q].total_cmp(&mass[p]).then(p.cmp(&q)));
            let keep = ((mass.len() as f64 * self.cfg.refine_fraction).ceil() as usize).max(1);
            let mut chosen = vec![false; mass.len()];
            for &j in order.iter().take(keep) {
                chosen[j] = true;
            }
            let mids = knots::refine(&g.samples, self.cfg.transition, n, self.cfg.min_gap, |j| chosen[j]);
            let g = &mut self.gains[gi];
            knots::insert(&mut g.samples, &mut g.values, &mids);
        }
        self.bounds = (0..self.gains.len()).map(|gi| self.knot_bounds(gi)).collect();
    }

    /// Trial value of knot (gi, j) moved by −step (sign 0) or +step (sign 1), within its bounds.
    fn moved(&self, gi: usize, j: usize, sign: usize, step: f64) -> f64 {
        let b = self.bounds[gi][j];
        let v = self.gains[gi].values[j] + if sign == 0 { -step } else { step };
        v.clamp(b[0].min(0.0), b[1].max(0.0))
    }
}

/// Knots evaluated together in one parallel round. Fixed (not the thread
/// count) so that the result does not depend on the number of threads.
const BATCH: usize = 4;

impl Run {
    /// Coordinate pattern search at one level, from the initial step `step0`
    /// (fraction of the range width); returns false when the evaluation
    /// budget is spent.
    ///
    /// Sweeps visit the knots in time order with a stride, so that the
    /// `BATCH` knots of one round lie about n / `BATCH` samples apart. A round
    /// evaluates ±step of its knots in parallel, then decides knot by knot in
    /// order: the better improving admissible move is applied at once and
    /// checked exactly (a rounding non-improvement is undone); a knot with no
    /// improving move halves its step; a knot whose trial windows meet a
    /// window changed earlier in the round is stale and goes back to the
    /// queue (re-evaluated in the next round).
    fn level<M: SampleMetric>(&mut self, search: &mut Search<'_, M>, step0: f64, min_step: f64) -> Result<bool> {
        let cfg = search.cfg;
        let mut slots: Vec<(usize, usize)> =
            search.gains.iter().enumerate().flat_map(|(gi, g)| (0..g.samples.len()).map(move |j| (gi, j))).collect();
        slots.sort_by_key(|&(gi, j)| (search.gains[gi].samples[j], gi, j));
        let m = slots.len();
        let stride = m.div_ceil(BATCH).max(1);
        let order: Vec<usize> =
            (0..stride).flat_map(|p| (0..BATCH).map(move |q| p + q * stride)).filter(|&i| i < m).collect();
        let widths: Vec<f64> = slots.iter().map(|&(gi, _)| search.width(gi)).collect();
        let mut steps: Vec<f64> = widths.iter().map(|w| step0 * w).collect();
        let active = |i: usize, steps: &[f64]| widths[i] > 0.0 && steps[i] >= min_step * widths[i];
        let mut scratch = Scratch::default();
        let mut undo = Undo::default();
        loop {
            let mut queue: std::collections::VecDeque<usize> =
                order.iter().copied().filter(|&i| active(i, &steps)).collect();
            if queue.is_empty() {
                return Ok(true);
            }
            while !queue.is_empty() {
                if crate::progress::cancelled() {
                    return Err(OgaError::Cancelled);
                }
                let budget = cfg.max_evaluations.saturating_sub(self.evaluations);
                if budget == 0 {
                    return Ok(false);
                }
                let batch: Vec<usize> = (0..BATCH).map_while(|_| queue.pop_front()).collect();
                let mut todo: Vec<(usize, usize, Move)> = Vec::new();
                for (bi, &i) in batch.iter().enumerate() {
                    let (gi, j) = slots[i];
                    for sign in [0, 1] {
                        let value = search.moved(gi, j, sign, steps[i]);
                        if value != search.gains[gi].values[j] {
                            todo.push((bi, sign, Move { gi, j, value }));
                        }
                    }
                }
                todo.truncate(budget);
                self.iterations += 1;
                let shared = &*search;
                let results: Vec<Trial> =
                    todo.par_iter().map_init(Scratch::default, |scr, (_, _, mv)| shared.trial(mv, scr)).collect();
                self.evaluations += results.len();
                crate::progress::advance(results.len() as u64);
                results.iter().for_each(|r| self.record(r));
                let mut changed: Vec<(usize, usize)> = Vec::new();
                let mut stale: Vec<usize> = Vec::new();
                for (bi, &i) in batch.iter().enumerate() {
                    let mine: Vec<(&Move, &Trial)> = todo
                        .iter()
                        .zip(&results)
                        .filter(|((b, _, _), _)| *b == bi)
                        .map(|((_, _, mv), t)| (mv, t))
                        .collect();
                    if mine.iter().any(|(_, t)| changed.iter().any(|&(lo, hi)| t.lo < hi && lo < t.hi)) {
                        stale.push(i);
                        continue;
                    }
                    let tol = IMPROVE_RTOL * self.best.abs();
                    // The better improving move (ties: the first, i.e. −step).
                    let best = mine
                        .iter()
                        .filter(|(_, t)| t.admissible && t.delta < -tol)
                        .min_by(|p, q| p.1.delta.total_cmp(&q.1.delta));
                    let accepted = match best {
                        Some(&(mv, t)) => {
                            let span = search.apply(mv, &mut scratch, &mut undo);
                            // A screened trial saw a shortened window: the exact
                            // one must respect the rule too (samples whose (2.30)
                            // differences see the change: first+1 ..= end+2).
                            let exact_ok = cfg.screen == 0.0
                                || span.map_or(true, |(a, k0, end)| search.violation_on(a, k0 + 1, end + 2).is_none());
                            if exact_ok && search.objective() < self.best - tol {
                                self.best = search.objective();
                                self.history.push(self.best);
                                self.accepted += 1;
                                let (lo, hi) = span.map_or((t.lo, t.hi), |(_, k0, end)| {
                                    (k0.saturating_sub(3).min(t.lo), (end + 3).max(t.hi))
                                });
                                changed.push((lo, hi));
                                true
                            } else {
                                // Rounding (or, screened, the exact window) made the
                                // move a non-improvement or inadmissible: undo it.
                                if !exact_ok {
                                    self.screen_undone += 1;
                                }
                                search.undo(&mut undo);
                                false
                            }
                        }
                        None => false,
                    };
                    // Pattern-search step control: halve on failure; on success
                    // multiply by `expand` (1: keep the step; 2: the classic
                    // expanding search), at most back to the level's initial step.
                    steps[i] = if accepted { (steps[i] * cfg.expand).min(step0 * widths[i]) } else { steps[i] * 0.5 };
                }
                for &i in stale.iter().rev() {
                    queue.push_front(i);
                }
            }
        }
    }

    fn record(&mut self, t: &Trial) {
        if !t.admissible {
            self.inadmissible += 1;
            self.violated[t.violated as usize] += 1;
        }
        if let Some((mem, win, rejoined)) = t.memory {
            self.window_sum += win as f64;
            self.window_count += 1;
            if rejoined {
                self.memories.push(mem as u32);
            } else {
                self.to_end += 1;
            }
        }
    }

    fn memory_stats(&mut self) -> MemoryStats {
        let m = &mut self.memories;
        m.sort_unstable();
        let q = |p: f64| m.get(((m.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(0) as usize;
        MemoryStats {
            rejoined: m.len(),
            to_end: self.to_end,
            min: q(0.0),
            median: q(0.5),
            p95: q(0.95),
            max: q(1.0),
            mean: if m.is_empty() { 0.0 } else { m.iter().map(|&v| v as f64).sum::<f64>() / m.len() as f64 },
            mean_window: if self.window_count == 0 { 0.0 } else { self.window_sum / self.window_count as f64 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::best_fixed::PathMetric;
    use crate::contour::{ContourOptions, ContourReference};
    use crate::drive::{simulate_axis, AxisInput, Schedule};
    use crate::kinematics::fkt;
    use crate::machine::AxisId;
    use crate::objective::ContourObjective;
    use crate::tool::Tool;

    #[test]
    fn option_names_parse_and_unknown_ones_name_the_field() {
        for p in [Placement::Arc, Placement::Time] {
            assert_eq!(p.as_str().parse::<Placement>().unwrap(), p);
        }
        for t in [Term::MeanAbs, Term::MeanSquare] {
            assert_eq!(t.as_str().parse::<Term>().unwrap(), t);
        }
        for r in [Rule::PerSample { neighbourhood: 3 }, Rule::Reversal, Rule::Whole] {
            assert_eq!(Rule::from_name(r.as_str(), 3).unwrap(), r);
        }
        for (e, field) in [
            ("knot".parse::<Placement>().unwrap_err(), "placement"),
            ("max".parse::<Term>().unwrap_err(), "objective"),
            (Rule::from_name("local", 0).unwrap_err(), "rule"),
        ] {
            let e = e.to_string();
            assert!(e.contains(field), "{e}");
        }
    }

    /// A Y–Z loop with a Z reversal, from rest to rest, at Te = 6 ms.
    struct Case {
        m: Machine,
        joints: Vec<[f64; 5]>,
        x: Vec<Vec<f64>>,
        s: Vec<f64>,
        axes: Vec<SearchAxis>,
        reference: ContourReference,
    }

    fn case(n: usize, tuned: Tuned) -> Case {
        let m = Machine::mikron_ucp710();
        let joints: Vec<[f64; 5]> = (0..n)
            .map(|k| {
                let u = k as f64 / (n - 1) as f64;
                let p = 0.5 * (1.0 - (std::f64::consts::PI * u).cos()); // rest to rest
                let th = 1.5 * std::f64::consts::PI * p;
                [0.0, 12.0 * th.sin(), 6.0 * (1.0 - th.cos()), 0.0, 0.0]
            })
            .collect();
        let x = vec![joints.iter().map(|q| q[1]).collect(), joints.iter().map(|q| q[2]).collect()];
        let mut s = vec![0.0];
        for k in 1..n {
            s.push(
                s[k - 1]
                    + ((joints[k][1] - joints[k - 1][1]).powi(2) + (joints[k][2] - joints[k - 1][2]).powi(2)).sqrt(),
            );
        }
        let ax = |axis, kp: f64, kf: f64| SearchAxis {
            axis,
            tuned,
            initial: Gains { kp, kf, kg: 1.0 },
            kp_range: [0.9, 2.7],
            kf_range: [0.0, 1.08],
            kg_range: [0.5, 1.5],
            lambda_p: 0.0,
            lambda_f: 0.0,
        };
        let axes = vec![ax(AxisId::Y, 1.2, 0.8), ax(AxisId::Z, 1.8, 0.7)];
        let clu: Vec<f64> = fkt(&m, &joints).unwrap().into_iter().flatten().collect();
        let reference =
            ContourReference::new(&clu, Tool::ball(5.0).unwrap(), 5.0, 0.0, ContourOptions::default()).unwrap();
        Case { m, joints, x, s, axes, reference }
    }

    fn warm_of(c: &Case, n: usize, shaped: bool) -> Vec<Vec<Gains>> {
        c.axes
            .iter()
            .map(|ax| {
                (0..n)
                    .map(|k| {
                        // A shaped warm start (as OGA(b) returns) must be kept, not flattened.
                        let wiggle = if shaped { 0.05 * (k as f64 * 0.05).sin() } else { 0.0 };
                        Gains { kf: ax.initial.kf + wiggle, ..ax.initial }
                    })
                    .collect()
            })
            .collect()
    }

    fn full_x(c: &Case, a: usize, sched: &[Gains]) -> Vec<f64> {
        let kp: Vec<f64> = sched.iter().map(|g| g.kp).collect();
        let kf: Vec<f64> = sched.iter().map(|g| g.kf).collect();
        let kg: Vec<f64> = sched.iter().map(|g| g.kg).collect();
        let inp = AxisInput {
            axis: c.axes[a].axis,
            x_ref: &c.x[a],
            kp: Schedule::PerSample(&kp),
            kf: Schedule::PerSample(&kf),
            kg: Schedule::PerSample(&kg),
        };
        simulate_axis(&c.m, 0.006, &inp, DriveOptions::default()).unwrap().x
    }

    fn direct_metric(c: &Case, obj: &ContourObjective, xs: &[Vec<f64>]) -> f64 {
        let q: Vec<[f64; 5]> = (0..c.joints.len()).map(|k| [0.0, xs[0][k], xs[1][k], 0.0, 0.0]).collect();
        obj.metric(&q)
    }

    fn cfg() -> OptimiseConfig {
        // one exact stage of arc-length knots (the tests of the mechanism)
        OptimiseConfig {
            knots: 8,
            placement: Placement::Arc,
            transition: 6,
            reversal_knots: 5,
            step: 0.1,
            min_step: 0.01,
            max_evaluations: 600,
            min_gap: 4,
            stages: 1,
            screen: 0.0,
            early_min_step: 0.0,
            stage_step: 1.0,
            rule: Rule::PerSample { neighbourhood: 0 },
            ..Default::default()
        }
    }

    #[test]
    fn windowed_trial_and_splice_equal_full_resimulation() {
        // Issue 8: one trial re-simulates the moved axis from its snapshot at the
        // knot until its drive state is bit-identical to the stored one, and
        // recomputes the contour terms (3.4) of that window only. Against a full
        // re-simulation of the modified schedule: the spliced trajectory and the
        // re-summed metric agree exactly (tolerance 0); the incremental Δ agrees
        // to the rounding of a different summation order (1e-12 relative).
        let n = 500;
        let c = case(n, Tuned::Both);
        let warm = warm_of(&c, n, true);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        let mut rejoined = 0;
        let mut admissible = 0;
        let mut stopped = 0;
        for (gi, j, dv) in [(0, 2, 0.3), (1, 3, -0.2), (2, 1, 0.25), (3, 5, 0.1), (1, 0, 0.15), (3, 7, -0.3)] {
            let mut search =
                prepare(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg(), &obj, DriveOptions::default())
                    .unwrap();
            let before = search.objective();
            assert_eq!(
                before,
                direct_metric(
                    &c,
                    &obj,
                    &c.x.iter().enumerate().map(|(a, _)| search.tracks[a].x.clone()).collect::<Vec<_>>()
                )
            );
            let mv = Move { gi, j, value: dv };
            let mut scr = Scratch::default();
            let t = search.trial(&mv, &mut scr);
            match t.memory {
                Some((mem, window, joined)) => {
                    if joined {
                        assert!(window < n - search.gains[gi].samples[j], "the window stops before the end");
                    }
                    eprintln!(
                        "move {gi}/{j} at {}: memory {mem}, window {window}, rejoined {joined}",
                        search.gains[gi].samples[j]
                    );
                }
                // A changed schedule without a window: the trial stopped at a
                // violation of the rule inside it.
                None => {
                    assert!(!t.admissible && t.violated < 5, "move {gi}/{j} changes the schedule");
                    stopped += 1;
                }
            }
            // The exact window of the applied move (no rule stop): its drive memory.
            if let Some((_, _, end)) = search.apply(&mv, &mut scr, &mut Undo::default()) {
                if end < n {
                    rejoined += 1;
                }
            }
            // Full re-simulation of the modified schedule.
            let a = search.gains[gi].axis;
            let g = &search.gains[gi];
            let off = expand(&g.samples, &g.values, search.cfg.transition, n);
            let mut sched = warm[a].clone();
            for k in 0..n {
                set(&mut sched[k], g.which, gain_value(pick(warm[a][k], g.which), off[k], g.range));
            }
            assert_eq!(search.sched[a], sched);
            let xa = full_x(&c, a, &sched);
            assert_eq!(search.tracks[a].x, xa, "spliced trajectory of move {gi}/{j}");
            let xs: Vec<Vec<f64>> =
                (0..2).map(|b| if b == a { xa.clone() } else { search.tracks[b].x.clone() }).collect();
            let full = direct_metric(&c, &obj, &xs);
            assert_eq!(search.objective(), full, "re-summed metric of move {gi}/{j}");
            if t.admissible {
                admissible += 1;
                assert!(((before + t.delta) - full).abs() <= 1e-12 * full, "Δ {} vs {}", t.delta, full - before);
                assert!(t.delta != 0.0);
            }
        }
        eprintln!("{stopped} of 6 trials stopped at a violation");
        assert!(rejoined >= 3, "the drive memory is finite: {rejoined} of 6 windows rejoined");
        assert!(admissible >= 3, "{admissible} of 6 moves admissible");
    }

    #[test]
    fn undo_restores_the_search_state_bit_for_bit() {
        // A rejected move is taken back from what apply overwrote (not from a
        // copy of the whole state): knots, offsets, schedule, tracks and the
        // terms and running sums of (3.4) must be the ones before, bit for bit.
        let n = 400;
        let c = case(n, Tuned::Both);
        let warm = warm_of(&c, n, true);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        let mut search =
            prepare(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg(), &obj, DriveOptions::default()).unwrap();
        let state = |s: &Search<'_, ContourObjective>| {
            format!(
                "{:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                s.gains,
                s.off,
                s.sched,
                s.tracks.iter().map(|t| (&t.x, &t.stats, &t.states)).collect::<Vec<_>>(),
                s.terms.terms,
                s.terms.cum,
                s.terms.states.iter().map(|st| (st.k, st.seg_l, st.seg_c, st.lam_c, st.lam_l)).collect::<Vec<_>>(),
                s.penalty,
                s.objective()
            )
        };
        let mut scr = Scratch::default();
        let mut undo = Undo::default();
        let mut changed = 0;
        for (gi, j, dv) in [(0, 2, 0.3), (1, 3, -0.2), (2, 1, 0.25), (3, 5, 0.1), (3, 7, -0.3), (0, 0, 0.0)] {
            // A kept move first, so that the undone one starts from a modified state.
            search.apply(&Move { gi, j: (j + 1) % 8, value: dv * 0.5 }, &mut scr, &mut undo);
            let before = state(&search);
            let span = search.apply(&Move { gi, j, value: dv }, &mut scr, &mut undo);
            if span.is_some() {
                changed += 1;
                assert_ne!(state(&search), before, "move {gi}/{j} changes the state");
            }
            search.undo(&mut undo);
            assert_eq!(state(&search), before, "undo of move {gi}/{j}");
        }
        assert!(changed >= 4, "{changed} of 6 moves changed the schedule");
    }

    /// The done-means of issue 8 on one outcome: initial metric = the warm
    /// start's, strictly better result, monotone history, the returned
    /// trajectory = a full re-simulation of the returned schedule, gains in
    /// range, (2.29)–(2.38) per sample under the relative rule against the
    /// *warm start* (whatever the stages and screening did; its worst over
    /// ±`w` samples with `w` > 0), metric = a direct evaluation.
    fn check_outcome(c: &Case, obj: &ContourObjective, warm: &[Vec<Gains>], out: &OptimiseOutcome, n: usize) {
        check_outcome_within(c, obj, warm, out, n, 0)
    }

    fn check_outcome_within(
        c: &Case,
        obj: &ContourObjective,
        warm: &[Vec<Gains>],
        out: &OptimiseOutcome,
        n: usize,
        w: usize,
    ) {
        {
            let warm_x: Vec<Vec<f64>> = (0..2).map(|a| full_x(c, a, &warm[a])).collect();
            assert_eq!(out.initial_metric, direct_metric(c, obj, &warm_x));
            assert!(out.metric < out.initial_metric * 0.99, "{} vs {}", out.metric, out.initial_metric);
            assert!(out.history.windows(2).all(|w| w[1] < w[0]));
            assert!(out.accepted > 0 && out.memory.rejoined > 0);
            // `a` indexes the two axes of several parallel arrays (warm, out.*, c.axes, c.x).
            #[allow(clippy::needless_range_loop)]
            for a in 0..2 {
                let sched: Vec<Gains> =
                    (0..n).map(|k| Gains { kp: out.kp[a][k], kf: out.kf[a][k], kg: out.kg[a][k] }).collect();
                assert_eq!(full_x(c, a, &sched), out.x[a]);
                assert!(
                    out.kp[a].iter().all(|&v| (0.9..=2.7).contains(&v))
                        && out.kf[a].iter().all(|&v| (0.0..=1.08).contains(&v))
                );
                // (2.29)–(2.38) per sample under the relative rule against the warm start.
                let lim = AxisLimits::of(&c.m, c.axes[a].axis);
                let drive = AxisDrive::new(&c.m, c.axes[a].axis, 0.006, DriveOptions::default()).unwrap();
                let wt = AxisTrack::simulate(&drive, &c.x[a], &warm[a]);
                let ft = AxisTrack::simulate(&drive, &c.x[a], &sched);
                let util = |t: &AxisTrack| -> Vec<[f64; 5]> {
                    (0..n)
                        .map(|k| {
                            if k == 0 {
                                [0.0; 5]
                            } else {
                                rule::sample_utilisation(&lim, 0.006, |i| t.x[i], &t.stats[k], k)
                            }
                        })
                        .collect()
                };
                let (wu, fu) = (util(&wt), util(&ft));
                for k in 1..n {
                    for q in 0..5 {
                        let near = wu[k.saturating_sub(w)..=(k + w).min(n - 1)].iter().fold(0.0f64, |m, u| m.max(u[q]));
                        assert!(
                            fu[k][q] <= near.max(1.0) * (1.0 + 1e-9),
                            "axis {a} sample {k} constraint {q}: {} vs warm {near} within ±{w}",
                            fu[k][q],
                        );
                    }
                }
            }
            assert_eq!(out.metric, direct_metric(c, obj, &out.x));
        }
    }

    #[test]
    fn optimiser_never_worse_in_range_and_constraints_hold_per_sample() {
        let n = 400;
        let c = case(n, Tuned::Both);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        for shaped in [false, true] {
            let warm = warm_of(&c, n, shaped);
            let out =
                optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg(), &obj, DriveOptions::default())
                    .unwrap();
            check_outcome(&c, &obj, &warm, &out, n);
        }
        // The default rule: the warm start's worst over ±DEFAULT_NEIGHBOURHOOD
        // samples, checked as such.
        let warm = warm_of(&c, n, true);
        let run = |rule| {
            let cfg = OptimiseConfig { rule, ..cfg() };
            optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg, &obj, DriveOptions::default()).unwrap()
        };
        let w = rule::DEFAULT_NEIGHBOURHOOD;
        assert_eq!(OptimiseConfig::default().rule, Rule::PerSample { neighbourhood: w });
        let near = run(Rule::PerSample { neighbourhood: w });
        check_outcome_within(&c, &obj, &warm, &near, n, w);
    }

    #[test]
    fn stages_and_screened_trials_keep_the_result_exact_and_the_warm_start_rule() {
        // Stages restart from the previous stage's schedule with twice the
        // knots; the rule stays the warm start's. Screened trials stop their
        // re-simulation early; accepted moves are re-checked exactly. Both
        // must leave every done-means of `check_outcome` intact.
        let n = 400;
        let c = case(n, Tuned::Both);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        let warm = warm_of(&c, n, true);
        let one = optimise(
            &c.m,
            0.006,
            &c.x,
            &c.joints,
            &c.s,
            &c.axes,
            &warm,
            OptimiseConfig { max_evaluations: 100_000, ..cfg() },
            &obj,
            DriveOptions::default(),
        )
        .unwrap();
        assert!(one.evaluations < 100_000, "stage 0 converges within the budget");
        let staged_cfg = OptimiseConfig { stages: 3, max_evaluations: 100_000, ..cfg() };
        let staged =
            optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, staged_cfg, &obj, DriveOptions::default())
                .unwrap();
        check_outcome(&c, &obj, &warm, &staged, n);
        // Stage 0 is the single-stage run; later stages only improve on it.
        assert!(staged.metric < one.metric, "{} vs {}", staged.metric, one.metric);
        assert_eq!(staged.levels, 3);
        let count = |st: usize| staged.gains.iter().filter(|g| g.stage == st).map(|g| g.samples.len()).sum::<usize>();
        assert!(count(0) > 0 && count(1) > count(0) && count(2) > count(1), "{} {} {}", count(0), count(1), count(2));
        // Screened: exact and admissible all the same, and shorter trial windows.
        let screened_cfg = OptimiseConfig { screen: 1e-7, ..staged_cfg };
        let screened =
            optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, screened_cfg, &obj, DriveOptions::default())
                .unwrap();
        check_outcome(&c, &obj, &warm, &screened, n);
        assert!(
            screened.memory.mean_window < staged.memory.mean_window,
            "{} vs {}",
            screened.memory.mean_window,
            staged.memory.mean_window
        );
        // Deterministic on 1 and 2 threads with screening and stages.
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                optimise(
                    &c.m,
                    0.006,
                    &c.x,
                    &c.joints,
                    &c.s,
                    &c.axes,
                    &warm,
                    screened_cfg,
                    &obj,
                    DriveOptions::default(),
                )
                .unwrap()
            })
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn coarse_early_stages_spend_fewer_trials_and_keep_every_done_means() {
        // early_min_step / stage_step: the earlier stages stop at a coarser
        // step and later ones start at a smaller one; the outcome keeps the
        // guarantees of `check_outcome` (exact, admissible against the warm
        // start, never worse) and uses fewer trials than the plain stages.
        let n = 400;
        let c = case(n, Tuned::Both);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        let warm = warm_of(&c, n, true);
        let plain = OptimiseConfig { stages: 3, max_evaluations: 100_000, screen: 1e-7, ..cfg() };
        let coarse = OptimiseConfig { early_min_step: 0.05, stage_step: 0.5, ..plain };
        let run = |cfg: OptimiseConfig| {
            optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg, &obj, DriveOptions::default()).unwrap()
        };
        let (p, q) = (run(plain), run(coarse));
        check_outcome(&c, &obj, &warm, &q, n);
        assert!(q.evaluations < p.evaluations, "{} vs {}", q.evaluations, p.evaluations);
        assert_eq!(q.levels, 3);
        for (field, bad) in [
            ("early_min_step", OptimiseConfig { early_min_step: -1.0, ..plain }),
            ("stage_step", OptimiseConfig { stage_step: 0.0, ..plain }),
        ] {
            let e = optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, bad, &obj, DriveOptions::default())
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{e}");
        }
    }

    #[test]
    fn bit_identical_on_one_and_two_threads_and_refinement_only_improves() {
        let n = 300;
        let c = case(n, Tuned::Kf);
        let warm = warm_of(&c, n, false);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        let cfg = OptimiseConfig { refine: 2, refine_fraction: 0.5, max_evaluations: 2000, ..cfg() };
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg, &obj, DriveOptions::default())
                    .unwrap()
            })
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(one, two);
        assert!(one.levels >= 2, "levels {}", one.levels);
        assert!(one.gains.iter().all(|g| g.samples.len() > 8), "refinement added knots");
        assert!(one.history.windows(2).all(|w| w[1] < w[0]));
    }

    #[test]
    fn bad_inputs_name_the_field() {
        let n = 100;
        let c = case(n, Tuned::Kf);
        let obj = ContourObjective::new(&c.m.kinematics, &c.reference, c.joints[0]);
        let mut warm = warm_of(&c, n, false);
        warm[1][37].kf = 1.5;
        let e = optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, cfg(), &obj, DriveOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("kf_Z") && e.contains("37"), "{e}");
        let warm = warm_of(&c, n, false);
        let bad = OptimiseConfig { knots: 0, ..cfg() };
        assert!(
            optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, bad, &obj, DriveOptions::default()).is_err()
        );
        let bad = OptimiseConfig { refine_fraction: 0.0, ..cfg() };
        assert!(optimise(&c.m, 0.006, &c.x, &c.joints, &c.s, &c.axes, &warm, bad, &obj, DriveOptions::default())
            .unwrap_err()
            .to_string()
            .contains("refine_fraction"));
    }
}
