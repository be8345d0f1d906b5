//! The relative-feasibility rule of the whole-trajectory optimiser, per
//! sample (thesis (2.29)–(2.38) with the rule of ARCHITECTURE.md).
//!
//! OGA(b) applies the rule per decision: a candidate may violate a limit no
//! more than holding the current gains does *over that window*. The
//! optimiser changes a whole trajectory, so the faithful reading is per
//! sample against the warm start: a schedule is admissible iff at every
//! sample k and for every constraint c, util_c(k) ≤ max(1, warm util_c at k)
//! (the warm start may only be matched where it already violates a limit —
//! stick–slip jerk spikes at reversals — and must respect the limit
//! elsewhere). `neighbourhood` w > 0 takes the warm start's worst utilisation
//! over samples k−w..k+w instead, so that a stick–slip spike that moves by a
//! sample or two is not rejected for its timing alone. [`Rule::Reversal`]
//! is the reversal rule of the admissible ranges (`constraints::split_violation`,
//! K^F,max (2.42)) carried over to a whole schedule: inside each run of
//! reversal instants of the warm start's response (a velocity zero or sign
//! change, plus the friction settling time), a *kinematic* limit that the warm
//! start violates somewhere in that run may be reached anywhere in the run up
//! to the warm start's worst utilisation there; the stick–slip spike belongs
//! to its reversal, and its timing moves with the gains. Outside the runs, and
//! for the currents always, the strict per-sample rule applies.
//! [`Rule::Whole`] is the looser whole-trajectory rule (any sample may reach
//! the warm start's worst utilisation of that constraint), kept for comparison.

use crate::constraints::{is_reversal_instant, reversal_settle_s, reversal_span, AxisLimits};
use crate::drive::CurrentStats;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Per sample against the warm start's utilisation over ±`neighbourhood` samples.
    PerSample { neighbourhood: usize },
    /// Per sample, except kinematic limits inside the warm start's reversal runs
    /// (see the module docs).
    Reversal,
    /// Against the warm start's worst utilisation over the whole trajectory.
    Whole,
}

impl Rule {
    /// The name of the rule's kind (the Python option).
    pub fn as_str(self) -> &'static str {
        match self {
            Rule::PerSample { .. } => "per_sample",
            Rule::Reversal => "reversal",
            Rule::Whole => "whole",
        }
    }

    /// The rule named `name`; `neighbourhood` is the window of `"per_sample"`.
    pub fn from_name(name: &str, neighbourhood: usize) -> crate::errors::Result<Rule> {
        [Rule::PerSample { neighbourhood }, Rule::Reversal, Rule::Whole]
            .into_iter()
            .find(|r| r.as_str() == name)
            .ok_or_else(|| {
                crate::errors::OgaError::input(
                    "rule",
                    format!("must be \"per_sample\", \"reversal\" or \"whole\", got {name:?}"),
                )
            })
    }
}

/// The warm start of one axis as the rules need it: per-sample utilisation,
/// response positions and K^P schedule (the reversal runs' settling time).
pub struct WarmAxis<'a> {
    pub util: &'a [[f64; 5]],
    pub x: &'a [f64],
    pub kp: &'a [f64],
    pub te: f64,
}

/// Maximal runs [lo, hi] of reversal instants of `x` (samples ≥ 1): the span
/// after a reversal uses the K^P of the warm schedule at that sample.
pub fn reversal_runs(w: &WarmAxis) -> Vec<(usize, usize)> {
    let n = w.x.len();
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for k in 1..n {
        let span = reversal_span(w.te, reversal_settle_s(Some(w.kp[k])));
        if !is_reversal_instant(w.x, k, span) {
            continue;
        }
        match runs.last_mut() {
            Some(r) if r.1 + 1 == k => r.1 = k,
            _ => runs.push((k, k)),
        }
    }
    runs
}

/// The default window of [`Rule::PerSample`], samples either side. The jerk
/// of sample k is a third difference of x_{k−3..k} (2.30), so a stick–slip
/// spike of the response shows in the utilisation of up to four consecutive
/// samples, and a gain change that moves the breakaway by one or two samples
/// moves the whole pattern: a window of 2 (half the stencil) admits that
/// shift, at most as high as the warm start's own spike there, and keeps
/// the plain limit wherever the warm start respects it within ±2 samples.
/// (OGA(b)'s rule of ARCHITECTURE.md compares worsts over its whole
/// decision window, 25 samples.) On freeform_5axis the strict window 0
/// converges at −73.0 % below r0, this one at −80.6 % (issue 18).
pub const DEFAULT_NEIGHBOURHOOD: usize = 2;

/// Kinematic constraints (v, a, j): the ones the reversal rule may relax.
const KINEMATIC: usize = 3;

/// Relative slack for rounding when comparing utilisations.
pub const RULE_TOL: f64 = 1e-9;

/// Utilisation [v, a, j, i, di] of sample k ≥ 1 from x_{k−3..k} (the axis at
/// rest before sample 0: x_{−1} = x_{−2} = x_0) and the current statistics of
/// the interval ((k−1)Te, kTe]; the differences of (2.30) as in
/// `constraints::window_utilisation`.
#[inline]
pub fn sample_utilisation(
    lim: &AxisLimits,
    te: f64,
    x: impl Fn(usize) -> f64,
    stats: &CurrentStats,
    k: usize,
) -> [f64; 5] {
    let at = |i: isize| x(i.max(0) as usize);
    let k = k as isize;
    let (xn, x0, x1, x2) = (at(k), at(k - 1), at(k - 2), at(k - 3));
    let d1 = xn - x0;
    let d2 = xn - 2.0 * x0 + x1;
    let d3 = xn - 3.0 * x0 + 3.0 * x1 - x2;
    [
        d1.abs() * (1.0 / (lim.v_max * te)),
        d2.abs() * (1.0 / (lim.a_max * te * te)),
        d3.abs() * (1.0 / (lim.j_max * te * te * te)),
        stats.i_util_max,
        stats.di_abs_max / lim.di_max,
    ]
}

/// The allowed utilisation of each sample (already including max(1, ·) and
/// the rounding slack), from the warm start's per-sample utilisation.
pub fn allowed(rule: Rule, w: &WarmAxis) -> Vec<[f64; 5]> {
    let warm = w.util;
    let n = warm.len();
    let cap = |u: [f64; 5]| u.map(|v| v.max(1.0) * (1.0 + RULE_TOL));
    match rule {
        Rule::Reversal => {
            let mut out: Vec<[f64; 5]> = warm.iter().map(|u| cap(*u)).collect();
            for (lo, hi) in reversal_runs(w) {
                for c in 0..KINEMATIC {
                    let worst = warm[lo..=hi].iter().fold(0.0f64, |m, u| m.max(u[c]));
                    if worst > 1.0 {
                        let allow = worst * (1.0 + RULE_TOL);
                        out[lo..=hi].iter_mut().for_each(|a| a[c] = allow);
                    }
                }
            }
            out
        }
        Rule::Whole => {
            let worst = warm.iter().fold([0.0f64; 5], |m, u| std::array::from_fn(|c| m[c].max(u[c])));
            vec![cap(worst); n]
        }
        Rule::PerSample { neighbourhood: w } => (0..n)
            .map(|k| {
                let lo = k.saturating_sub(w);
                let hi = (k + w).min(n - 1);
                cap(warm[lo..=hi].iter().fold([0.0f64; 5], |m, u| std::array::from_fn(|c| m[c].max(u[c]))))
            })
            .collect(),
    }
}

/// True when every constraint of sample k is within its allowance.
#[inline]
pub fn within(u: &[f64; 5], allowed: &[f64; 5]) -> bool {
    violation(u, allowed).is_none()
}

/// The first constraint (0 = v, 1 = a, 2 = j, 3 = I, 4 = ΔI) over its allowance.
/// Written as `!(u <= allowed)` so that a NaN utilisation counts as a violation.
#[inline]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn violation(u: &[f64; 5], allowed: &[f64; 5]) -> Option<usize> {
    (0..5).find(|&c| !(u[c] <= allowed[c]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::{per_sample_utilisation, window_utilisation};

    #[test]
    fn sample_utilisation_matches_2_30_of_the_constraints_module() {
        // (2.30) differences with the at-rest history, and the current columns.
        let lim = AxisLimits { v_max: 10.0, a_max: 100.0, j_max: 1000.0, di_max: 0.5 };
        let te = 0.006;
        let x: Vec<f64> = (0..50).map(|k| (k as f64 * 0.13).sin() * 0.01).collect();
        let stats: Vec<CurrentStats> = (0..50)
            .map(|k| CurrentStats { i_abs_max: 1.0, di_abs_max: 0.01 * k as f64, i_util_max: 0.02 * k as f64 })
            .collect();
        let iu: Vec<f64> = stats.iter().map(|s| s.i_util_max).collect();
        let di: Vec<f64> = stats.iter().map(|s| s.di_abs_max).collect();
        let rows = per_sample_utilisation(&lim, te, &x, &iu, &di).unwrap();
        for k in 1..50 {
            let u = sample_utilisation(&lim, te, |i| x[i], &stats[k], k);
            for c in 0..5 {
                assert!((u[c] - rows[k][c]).abs() <= 1e-12 * rows[k][c].max(1.0), "sample {k} constraint {c}");
            }
        }
        // The worst over samples 1.. equals the window utilisation of the core's searches.
        let w = window_utilisation(&lim, te, [x[0]; 3], &x[1..], &stats[1..]);
        let worst_j = (1..50).map(|k| sample_utilisation(&lim, te, |i| x[i], &stats[k], k)[2]).fold(0.0, f64::max);
        assert_eq!(w.j, worst_j);
    }

    #[test]
    fn per_sample_rule_is_stricter_than_whole_trajectory_rule() {
        // Warm start: jerk 3× the limit at sample 2 only (a stick–slip spike).
        let warm = vec![
            [0.5, 0.5, 0.2, 0.1, 0.1],
            [0.5, 0.5, 0.4, 0.1, 0.1],
            [0.5, 0.5, 3.0, 0.1, 0.1],
            [0.5, 0.5, 0.3, 0.1, 0.1],
            [0.5, 0.5, 0.2, 0.1, 0.1],
        ];
        let (x, kp) = ([0.0, 1.0, 2.0, 3.0, 4.0], [1.0; 5]);
        let w = WarmAxis { util: &warm, x: &x, kp: &kp, te: 0.006 };
        let strict = allowed(Rule::PerSample { neighbourhood: 0 }, &w);
        let near = allowed(Rule::PerSample { neighbourhood: 1 }, &w);
        let whole = allowed(Rule::Whole, &w);
        let spike_moved = [0.5, 0.5, 2.5, 0.1, 0.1];
        // The spike may stay where it was, at most as high ...
        assert!(within(&spike_moved, &strict[2]) && !within(&[0.5, 0.5, 3.1, 0.1, 0.1], &strict[2]));
        // ... but not move to a sample where the warm start respects the limit,
        assert!(!within(&spike_moved, &strict[3]));
        // unless within the neighbourhood, and anywhere under the whole-trajectory rule.
        assert!(within(&spike_moved, &near[3]) && !within(&spike_moved, &near[4]));
        assert!(within(&spike_moved, &whole[0]) && within(&spike_moved, &whole[4]));
        // Below the limit the allowance is the limit itself: 1.0 (plus rounding slack).
        assert!(
            within(&[1.0, 1.0, 1.0, 1.0, 1.0], &strict[0]) && !within(&[1.0 + 1e-6, 0.5, 0.2, 0.1, 0.1], &strict[0])
        );
    }

    #[test]
    fn reversal_rule_lets_a_stick_slip_spike_move_within_its_reversal_run_only() {
        // An axis that moves forward, reverses at sample 100 and moves back; the
        // warm start's jerk spikes to 3 J^max two samples after the reversal.
        let te = 0.006;
        let n = 300;
        let x: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 - 100.0;
                -t * t * 1e-4
            })
            .collect();
        let mut util = vec![[0.5, 0.5, 0.5, 0.5, 0.5]; n];
        util[102][2] = 3.0;
        util[102][3] = 2.0; // a current over its limit is never relaxed
        let kp = vec![1.0; n];
        let w = WarmAxis { util: &util, x: &x, kp: &kp, te };
        let runs = reversal_runs(&w);
        // The start from rest (d_0 = 0) and the reversal at 100 are the runs; the
        // span after each: 3 + ceil((0.05 + 3/(1·1000/60))/0.006) = 3 + 39 samples.
        let span = reversal_span(te, reversal_settle_s(Some(1.0)));
        assert_eq!(span, 42);
        assert_eq!(runs, vec![(1, 1 + span), (100, 101 + span)]);
        let (lo, hi) = runs[1];
        let rev = allowed(Rule::Reversal, &w);
        let strict = allowed(Rule::PerSample { neighbourhood: 0 }, &w);
        for k in 0..n {
            let inside = (lo..=hi).contains(&k);
            // jerk: the spike's size anywhere in its run, the plain limit elsewhere
            let want = if inside { 3.0 } else { 1.0 };
            assert!((rev[k][2] / (1.0 + RULE_TOL) - want).abs() < 1e-12, "sample {k}: {}", rev[k][2]);
            // velocity and acceleration never violated by the warm start: strict
            assert_eq!(rev[k][0], strict[k][0]);
            assert_eq!(rev[k][1], strict[k][1]);
            // currents stay per sample
            assert_eq!(rev[k][3], strict[k][3]);
        }
        // The rule is looser than the strict one and never looser than the whole-trajectory one.
        let whole = allowed(Rule::Whole, &w);
        for k in 0..n {
            for c in 0..5 {
                assert!(strict[k][c] <= rev[k][c] && rev[k][c] <= whole[k][c]);
            }
        }
    }
}
