//! Kinematic and current constraints on simulated responses (thesis
//! §2.3.4, (2.29)–(2.38)), as normalised utilisation (1.0 = at the limit),
//! and the one rule for instants where the reference itself is infeasible.
//!
//! Kinematics use the backward differences (2.30) of the actual positions,
//! with the already simulated history before a horizon. Currents use the
//! per-interval statistics of the drive at the current-loop rate: |I| against
//! f(V_m)/K_t (2.36) and |ΔI| against k_I·I^n (2.38).

use crate::differences::backward;
use crate::drive::CurrentStats;
use crate::errors::{OgaError, Result};
use crate::machine::{AxisId, Machine, KP_TO_PER_SECOND};

/// Limits of one axis in internal units (mm or deg, per second powers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    pub v_max: f64,
    pub a_max: f64,
    pub j_max: f64,
    /// ΔI^max of (2.38), A per current-loop sample.
    pub di_max: f64,
}

impl AxisLimits {
    pub fn of(machine: &Machine, axis: AxisId) -> AxisLimits {
        let a = machine.axis(axis);
        AxisLimits {
            v_max: a.v_max_internal(),
            a_max: a.a_max_internal(),
            j_max: a.j_max_internal(),
            di_max: a.current_increment_limit(),
        }
    }
}

/// Worst utilisation of each constraint over a window (1.0 = at the limit).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Utilisation {
    pub v: f64,
    pub a: f64,
    pub j: f64,
    /// |I| / I^max(V_m).
    pub i: f64,
    /// |ΔI| / ΔI^max.
    pub di: f64,
}

impl Utilisation {
    pub fn as_array(&self) -> [f64; 5] {
        [self.v, self.a, self.j, self.i, self.di]
    }

    /// The largest of the five utilisations.
    pub fn worst(&self) -> f64 {
        self.as_array().into_iter().fold(0.0, f64::max)
    }

    /// True when every constraint holds (utilisation ≤ 1).
    pub fn feasible(&self) -> bool {
        self.worst() <= 1.0
    }

    pub fn max(&self, o: &Utilisation) -> Utilisation {
        Utilisation {
            v: self.v.max(o.v),
            a: self.a.max(o.a),
            j: self.j.max(o.j),
            i: self.i.max(o.i),
            di: self.di.max(o.di),
        }
    }
}

/// Positions before a window, needed by (2.30): `[x_{k−2}, x_{k−1}, x_k]`
/// where x_k is the last sample before the window.
pub type History = [f64; 3];

/// Utilisation of the predicted positions `x[0..]` (samples k+1, k+2, …)
/// following `history`, with their current statistics.
pub fn window_utilisation(
    lim: &AxisLimits,
    te: f64,
    history: History,
    x: &[f64],
    stats: &[CurrentStats],
) -> Utilisation {
    let mut w = RunningUtilisation::new(lim, te, history);
    for (&xn, s) in x.iter().zip(stats) {
        w.push(xn, s);
    }
    w.u
}

/// [`window_utilisation`] sample by sample: the worst utilisation so far, so
/// that a simulation can stop at the first sample that decides a verdict.
#[derive(Debug, Clone, Copy)]
pub struct RunningUtilisation {
    /// Worst utilisation of the samples pushed so far.
    pub u: Utilisation,
    /// The last three positions (oldest first).
    hist: History,
    iv: f64,
    ia: f64,
    ij: f64,
    di_max: f64,
}

impl RunningUtilisation {
    pub fn new(lim: &AxisLimits, te: f64, history: History) -> RunningUtilisation {
        RunningUtilisation {
            u: Utilisation::default(),
            hist: history,
            iv: 1.0 / (lim.v_max * te),
            ia: 1.0 / (lim.a_max * te * te),
            ij: 1.0 / (lim.j_max * te * te * te),
            di_max: lim.di_max,
        }
    }

    /// The next position and the current statistics of its interval.
    #[inline]
    pub fn push(&mut self, xn: f64, s: &CurrentStats) {
        let [x2, x1, x0] = self.hist;
        // te^n·v, te^2·a, te^3·j from the position differences of (2.30).
        let [d1, d2, d3] = backward([xn, x0, x1, x2]);
        let u = &mut self.u;
        u.v = u.v.max(d1.abs() * self.iv);
        u.a = u.a.max(d2.abs() * self.ia);
        u.j = u.j.max(d3.abs() * self.ij);
        u.i = u.i.max(s.i_util_max);
        u.di = u.di.max(s.di_abs_max / self.di_max);
        self.hist = [x1, x0, xn];
    }
}

/// The relative-feasibility rule (ARCHITECTURE.md): a candidate is admissible
/// when, for each constraint, it stays within the limit, or — where even
/// holding the current gains violates that constraint (stick–slip at
/// reversals does this) — it violates no more than holding does.
/// `tol` is a relative slack for rounding (1e-9 is plenty).
pub fn admissible(candidate: &Utilisation, holding: &Utilisation, tol: f64) -> bool {
    admissible_below(candidate, &admissible_bounds(holding, tol))
}

/// The largest admissible utilisation of each constraint ([`admissible`]).
pub fn admissible_bounds(holding: &Utilisation, tol: f64) -> [f64; 5] {
    holding.as_array().map(|h| h.max(1.0) * (1.0 + tol))
}

/// [`admissible`] against bounds precomputed by [`admissible_bounds`].
#[inline]
pub fn admissible_below(candidate: &Utilisation, bounds: &[f64; 5]) -> bool {
    let c = candidate.as_array();
    (0..5).all(|i| c[i] <= bounds[i])
}

/// Whole-trajectory utilisation split by *motion-reversal instants*: samples
/// whose (2.30) stencil may straddle a reversal or a standstill of the
/// response itself, where friction (A.9) switches sign or static friction
/// grips and releases (stick–slip). There the backward differences of the
/// positions show jerk (and acceleration) spikes whose size is set by the
/// friction jump and by where it falls inside the sampling interval, not by
/// the position gains: on the thesis-like part they vary between 4 and 12×J^max
/// from one K^F to the next, without trend.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SplitUtilisation {
    /// Worst utilisation over the other samples (currents: over every sample).
    pub regular: Utilisation,
    /// Worst kinematic (v, a, j) utilisation over the reversal instants
    /// (`i`, `di` are 0: currents are always `regular`).
    pub reversal: Utilisation,
    /// Reversal instants violating a kinematic limit (counted per sample).
    pub reversal_violations: usize,
}

impl SplitUtilisation {
    /// Worst over all samples (what a plain trajectory check reports).
    pub fn total(&self) -> Utilisation {
        self.regular.max(&self.reversal)
    }
}

/// How long after a reversal or standstill the velocity loop's response to
/// the friction jump lasts, s: the identified Y velocity loop ((3.1) and the
/// calibrated drive) settles to within 0.3 % of a step in 48 ms.
pub const REVERSAL_SETTLE_S: f64 = 0.05;

/// Time after a reversal or standstill during which the response still
/// carries the friction jump (A.9), s: the velocity loop's settling
/// ([`REVERSAL_SETTLE_S`]) plus, for a P position loop of gain `kp`
/// (m/min/mm), three of its time constants 1/(K^P·1000/60) — the friction
/// jump is a disturbance inside the position loop, so its response decays with
/// the closed loop's dominant pole, which K^P sets and K^F (outside the loop)
/// does not change. Without the second term (0.05 s) the breakaway of A after
/// its long standstill at the start of the thesis-like part left jerk above
/// J^max 15–20 samples later at K^P ≥ 2.3 and K^F,max fell to 0.02.
/// `kp = None` (an RST loop): the velocity loop's settling only.
pub fn reversal_settle_s(kp: Option<f64>) -> f64 {
    REVERSAL_SETTLE_S + kp.map_or(0.0, |k| 3.0 / (k * KP_TO_PER_SECOND))
}

/// Samples after a zero or sign-changing velocity difference that still count
/// as reversal instants at period `te`: the (2.30) stencil (3 samples) plus
/// `settle_s` ([`reversal_settle_s`]).
pub fn reversal_span(te: f64, settle_s: f64) -> usize {
    3 + (settle_s / te - 1e-9).ceil().max(0.0) as usize
}

/// True when sample k of `x` is a *reversal instant*: some first difference
/// d_m = x_m − x_{m−1} with m in [k − span, k + 1] has d_m·d_{m−1} ≤ 0
/// (d_0 = 0: the axis starts at rest), `span` = [`reversal_span`]. A sign
/// change of the sampled velocity sits within one sample of the true zero
/// crossing, and a stuck axis gives d = 0 exactly. Needs x[..=k+1] when it
/// exists (the result does not depend on later samples).
pub fn is_reversal_instant(x: &[f64], k: usize, span: usize) -> bool {
    let d = |m: usize| if m == 0 || m >= x.len() { 0.0 } else { x[m] - x[m - 1] };
    let lo = k.saturating_sub(span).max(1);
    let hi = (k + 1).min(x.len().saturating_sub(1));
    (lo..=hi).any(|m| d(m) * d(m - 1) <= 0.0)
}

/// The relative rule for a whole reference trajectory (K^F,max (2.42), where
/// the reference is the same K^P with K^F = 0):
/// - away from reversal instants, each constraint stays within
///   max(1, the reference's utilisation there) (exactly (2.42) when the
///   reference is feasible);
/// - at reversal instants, a kinematic constraint that the reference itself
///   violates at its reversals (friction stick–slip) is not held against the
///   candidate: no gain removes those spikes, and their size is not monotone
///   in the gain. Where the reference does not violate there, the plain
///   bound max(1, reference) applies as everywhere else.
///
/// Returns the index (0 v, 1 a, 2 j, 3 i, 4 di) of the first constraint that
/// fails, or None when `candidate` is admissible.
pub fn split_violation(candidate: &SplitUtilisation, reference: &SplitUtilisation, tol: f64) -> Option<usize> {
    let (cr, hr) = (candidate.regular.as_array(), reference.regular.as_array());
    let (cv, hv) = (candidate.reversal.as_array(), reference.reversal.as_array());
    (0..5).find(|&i| {
        let regular_bad = cr[i] > hr[i].max(1.0) * (1.0 + tol);
        let excused = hv[i] > 1.0;
        let reversal_bad = !excused && cv[i] > hv[i].max(1.0) * (1.0 + tol);
        regular_bad || reversal_bad
    })
}

/// Per-sample utilisation of a whole response (for reports): one row per
/// sample, columns v, a, j, i, di.
pub fn per_sample_utilisation(
    lim: &AxisLimits,
    te: f64,
    x: &[f64],
    i_util: &[f64],
    di_abs: &[f64],
) -> Result<Vec<[f64; 5]>> {
    if i_util.len() != x.len() || di_abs.len() != x.len() {
        return Err(OgaError::input("response", "position and current columns differ in length"));
    }
    let mut out = Vec::with_capacity(x.len());
    let hist0 = x.first().copied().unwrap_or(0.0);
    let (mut x2, mut x1, mut x0) = (hist0, hist0, hist0);
    for k in 0..x.len() {
        let xn = x[k];
        let [d1, d2, d3] = if k == 0 { [0.0; 3] } else { backward([xn, x0, x1, x2]) };
        out.push([
            d1.abs() / (lim.v_max * te),
            d2.abs() / (lim.a_max * te * te),
            d3.abs() / (lim.j_max * te * te * te),
            i_util[k],
            di_abs[k] / lim.di_max,
        ]);
        x2 = x1;
        x1 = x0;
        x0 = xn;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_match_2_30() {
        // (2.30): v = Δx/Te, a = Δ²x/Te², j = Δ³x/Te³ with history.
        let lim = AxisLimits { v_max: 1.0, a_max: 1.0, j_max: 1.0, di_max: 1.0 };
        let te = 0.5;
        let hist = [0.0, 0.0, 0.0];
        let x = [0.125]; // v = 0.25, a = 0.5, j = 1.0
        let u = window_utilisation(&lim, te, hist, &x, &[CurrentStats::default()]);
        assert!((u.v - 0.25).abs() < 1e-15 && (u.a - 0.5).abs() < 1e-15 && (u.j - 1.0).abs() < 1e-15);
    }

    #[test]
    fn relative_rule() {
        let ok = Utilisation { v: 0.5, a: 0.5, j: 0.9, i: 0.1, di: 0.1 };
        let hold_bad = Utilisation { j: 3.0, ..ok };
        assert!(admissible(&ok, &ok, 1e-9));
        assert!(!admissible(&Utilisation { j: 1.2, ..ok }, &ok, 1e-9));
        // Holding already violates jerk (3.0): a candidate at 2.5 is admissible, 3.5 is not.
        assert!(admissible(&Utilisation { j: 2.5, ..ok }, &hold_bad, 1e-9));
        assert!(!admissible(&Utilisation { j: 3.5, ..ok }, &hold_bad, 1e-9));
        // ...but it may not trade that for a new violation elsewhere.
        assert!(!admissible(&Utilisation { j: 2.5, v: 1.1, ..ok }, &hold_bad, 1e-9));
    }

    #[test]
    fn reversal_instants_cover_the_stencil_and_the_settling_time() {
        // 6 ms: span = 3 + ceil(0.05/0.006) = 12 samples after a zero or
        // sign-changing velocity difference, one sample before it; with a P
        // loop at K^P = 2.5 m/min/mm (K_v = 41.7 1/s) 3/K_v = 72 ms more.
        assert_eq!(reversal_span(0.006, reversal_settle_s(None)), 12);
        assert_eq!(reversal_span(0.001, reversal_settle_s(None)), 53);
        assert!((reversal_settle_s(Some(2.5)) - (0.05 + 0.072)).abs() < 1e-12);
        assert_eq!(reversal_span(0.006, reversal_settle_s(Some(2.5))), 3 + 21);
        // At rest up to sample 10, then up, reversing near sample 40, then down.
        let x: Vec<f64> =
            (0..100).map(|k| if k <= 10 { 0.0 } else { -((k - 10) as f64) * (k as f64 - 71.3) }).collect();
        let span = reversal_span(0.006, reversal_settle_s(None));
        let rev: Vec<usize> = (0..x.len()).filter(|&k| is_reversal_instant(&x, k, span)).collect();
        // d_m = 0 for m <= 10 (standstill: exact zeros) flags m = 1..=11.
        let d = |m: usize| x[m] - x[m - 1];
        let m0 = (12..x.len()).find(|&m| d(m) * d(m - 1) <= 0.0).unwrap();
        assert_eq!(m0, 42); // the vertex at 40.65 lies in (t_40, t_41]: d_41 > 0 > d_42
        let expected: Vec<usize> = (0..=11 + span).chain(m0 - 1..=m0 + span).collect();
        assert_eq!(rev, expected);
    }

    #[test]
    fn split_rule_excuses_only_what_the_reference_violates_at_reversals() {
        let ok = Utilisation { v: 0.5, a: 0.5, j: 0.9, i: 0.1, di: 0.1 };
        let feasible =
            SplitUtilisation { regular: ok, reversal: Utilisation { i: 0.0, di: 0.0, ..ok }, reversal_violations: 0 };
        // Reference feasible: (2.42) as printed, everywhere.
        assert_eq!(split_violation(&feasible, &feasible, 1e-9), None);
        let over_at_rev = SplitUtilisation { reversal: Utilisation { j: 1.2, ..feasible.reversal }, ..feasible };
        assert_eq!(split_violation(&over_at_rev, &feasible, 1e-9), Some(2));
        // Reference with stick–slip spikes (j = 8 at reversals): a candidate
        // with bigger spikes there (11) is admissible, ...
        let stick = SplitUtilisation {
            reversal: Utilisation { j: 8.0, ..feasible.reversal },
            reversal_violations: 9,
            ..feasible
        };
        let bigger = SplitUtilisation { reversal: Utilisation { j: 11.0, ..feasible.reversal }, ..feasible };
        assert_eq!(split_violation(&bigger, &stick, 1e-9), None);
        // ... but not one over J^max away from the reversals,
        let away = SplitUtilisation { regular: Utilisation { j: 1.01, ..ok }, ..bigger };
        assert_eq!(split_violation(&away, &stick, 1e-9), Some(2));
        // nor one over another limit at the reversals that the reference keeps.
        let acc = SplitUtilisation { reversal: Utilisation { a: 1.5, ..bigger.reversal }, ..bigger };
        assert_eq!(split_violation(&acc, &stick, 1e-9), Some(1));
        // Currents are never excused.
        let cur = SplitUtilisation { regular: Utilisation { i: 1.1, ..ok }, ..bigger };
        assert_eq!(split_violation(&cur, &stick, 1e-9), Some(3));
        assert_eq!(stick.total().j, 8.0);
    }

    #[test]
    fn per_sample_equals_window() {
        let lim = AxisLimits { v_max: 10.0, a_max: 100.0, j_max: 1000.0, di_max: 0.5 };
        let x: Vec<f64> = (0..40).map(|k| (k as f64 * 0.1).sin()).collect();
        let iu = vec![0.2; 40];
        let di = vec![0.1; 40];
        let rows = per_sample_utilisation(&lim, 0.006, &x, &iu, &di).unwrap();
        let stats: Vec<CurrentStats> =
            (0..37).map(|_| CurrentStats { i_abs_max: 0.0, di_abs_max: 0.1, i_util_max: 0.2 }).collect();
        let w = window_utilisation(&lim, 0.006, [x[0], x[1], x[2]], &x[3..], &stats);
        let worst_j = rows[3..].iter().map(|r| r[2]).fold(0.0, f64::max);
        assert_eq!(w.j, worst_j);
    }
}
