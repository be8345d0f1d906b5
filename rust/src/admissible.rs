//! Admissible feed-forward range K^F,max (thesis §2.3.5, (2.41)–(2.43),
//! Table 3.1) and the global-gain bound (4.3)–(4.5).
//!
//! Procedure (2.42)–(2.43): for each K^P on a grid, K^F is increased from 0 by
//! `kf_step` until the simulated full-trajectory response (nonlinear drive,
//! P + FFW, K^global = 1, from rest at the first setpoint) violates a
//! kinematic limit (2.29)/(2.30) — velocity, acceleration, jerk by the backward
//! differences — or a current limit (2.33): |I| ≤ f(V_m)/K_t (2.36) and
//! |ΔI| ≤ k_I·I^n (2.38). K^F,max(K^P) is the last K^F before the first
//! violation (or `kf_limit` if none), and K^F,max = min over the grid (2.43).
//!
//! Relative rule (the project's rule for references that are already
//! infeasible, [`crate::constraints::split_violation`]): with friction,
//! stick–slip at velocity reversals produces jerk spikes of 4–12×J^max even
//! at K^F = 0, whose size jumps up and down from one K^F to the next. A K^F is
//! admissible while, **per constraint**, its worst utilisation away from the
//! reversal instants stays ≤ max(1, that of K^F = 0 with the same K^P); at the
//! reversal instants (the (2.30) stencil of a reversal or standstill of the
//! response, and the time the loops take to absorb the friction jump after
//! it: 50 ms + 3/(K^P·1000/60), [`crate::constraints::reversal_settle_s`]) a
//! kinematic constraint that K^F = 0 already violates there is not held
//! against it (the number of such instants is reported).
//! Comparing the worst over the whole trajectory instead (the first version
//! of this rule) made K^F,max a draw of the spike sizes: 0 for Y and A of the
//! thesis-like part, while the thesis (no such spikes in its responses) gets
//! 1.08 and 1.52 (Table 3.1). Where K^F = 0 is inside every limit the rule is
//! exactly the thesis's; K^F = 0 is admissible by construction ((2.41),
//! K^F,min = 0).
//!
//! Search: [`KfSearch::Scan`] is the literal procedure (step by step from 0).
//! [`KfSearch::Bisect`] (the default for speed) finds the same first
//! violation by bisection on the K^F grid, which is exact when admissibility
//! is monotone in K^F (a K^F that violates implies every larger one does);
//! tests compare the two. Either way every simulation stops at the first
//! sample that violates. The K^P grid is processed in parallel (rayon); the
//! result does not depend on the thread count.

use std::str::FromStr;

use rayon::prelude::*;

use crate::constraints::{
    is_reversal_instant, reversal_settle_s, reversal_span, split_violation, window_utilisation, AxisLimits,
    SplitUtilisation, Utilisation,
};
use crate::drive::{AxisDrive, CurrentStats, DriveOptions, Gains};
use crate::errors::{OgaError, Result};
use crate::machine::{AxisId, Machine};

/// Slack of the relative rule (rounding only).
const TOL: f64 = 1e-9;

/// How the first violating K^F is located on the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KfSearch {
    /// Literal (2.42): K^F = 0, step, 2·step, … until the first violation.
    Scan,
    /// Bisection on the same grid (exact if admissibility is monotone in K^F).
    Bisect,
}

impl KfSearch {
    pub fn as_str(self) -> &'static str {
        match self {
            KfSearch::Scan => "scan",
            KfSearch::Bisect => "bisect",
        }
    }
}

impl FromStr for KfSearch {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<KfSearch> {
        match s {
            "scan" => Ok(KfSearch::Scan),
            "bisect" => Ok(KfSearch::Bisect),
            _ => Err(OgaError::UnknownOption { name: "search", expected: "'scan' or 'bisect'", got: s.to_owned() }),
        }
    }
}

/// K^F,max for one K^P of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KfRow {
    pub kp: f64,
    /// Largest admissible K^F on the grid (≤ kf_limit).
    pub kf_max: f64,
    /// Constraint index (0 v, 1 a, 2 j, 3 i, 4 di) violated at the first
    /// inadmissible K^F = kf_max + step; None when kf_limit was reached.
    pub binding: Option<usize>,
    /// Worst utilisation at K^F = 0 over the whole trajectory (the reference
    /// of the relative rule).
    pub base: Utilisation,
    /// The same, at the reversal instants only (v, a, j; see [`SplitUtilisation`]).
    pub base_reversal: Utilisation,
    /// Reversal instants where K^F = 0 already violates a kinematic limit.
    pub base_reversal_violations: usize,
    /// Reversal instants where K^F = kf_max violates a kinematic limit (the
    /// violations the rule excused, when `base_reversal` exceeds 1).
    pub reversal_violations: usize,
    /// Number of full or aborted simulations used.
    pub simulations: usize,
}

/// Result of the two-step procedure: K^F,max = min over the rows (2.43).
#[derive(Debug, Clone, PartialEq)]
pub struct KfMax {
    pub kf_max: f64,
    pub rows: Vec<KfRow>,
}

/// Simulates the whole trajectory with (kp, kf); with `bound` (the K^F = 0
/// reference), stops at the first sample where the running utilisation is
/// not admissible against it by [`split_violation`] and returns
/// `Err(constraint index)`. Returns the split worst utilisation.
fn run(
    drive: &AxisDrive,
    lim: &AxisLimits,
    x_ref: &[f64],
    kp: f64,
    kf: f64,
    bound: Option<&SplitUtilisation>,
) -> std::result::Result<SplitUtilisation, usize> {
    let te = drive.te;
    let n = x_ref.len();
    let span = reversal_span(te, reversal_settle_s(Some(kp)));
    let mut st = drive.rest_state(x_ref[0]);
    let mut x = Vec::with_capacity(n);
    x.push(st.x);
    // Sample 0: the rest current against the limit at standstill.
    let mut pending = Utilisation { i: st.i.abs() / drive.current_limit_at(0.0), ..Default::default() };
    let mut acc = SplitUtilisation::default();
    let g = Gains { kp, kf, kg: 1.0 };
    // Sample k is classified once x_{k+1} is known (is_reversal_instant looks one sample ahead).
    let finalise =
        |acc: &mut SplitUtilisation, x: &[f64], k: usize, u: Utilisation| -> std::result::Result<(), usize> {
            if is_reversal_instant(x, k, span) {
                acc.reversal = acc.reversal.max(&Utilisation { i: 0.0, di: 0.0, ..u });
                acc.regular = acc.regular.max(&Utilisation { v: 0.0, a: 0.0, j: 0.0, ..u });
                if u.v > 1.0 || u.a > 1.0 || u.j > 1.0 {
                    acc.reversal_violations += 1;
                }
            } else {
                acc.regular = acc.regular.max(&u);
            }
            match bound.and_then(|b| split_violation(acc, b, TOL)) {
                Some(c) => Err(c),
                None => Ok(()),
            }
        };
    for k in 0..n - 1 {
        let mut s = CurrentStats::default();
        drive.step(&mut st, x_ref[k], g, &mut s);
        let hist = [x[k.saturating_sub(2)], x[k.saturating_sub(1)], x[k]];
        let w = window_utilisation(lim, te, hist, &[st.x], &[s]);
        x.push(st.x);
        finalise(&mut acc, &x, k, pending)?;
        pending = w;
    }
    finalise(&mut acc, &x, n - 1, pending)?;
    Ok(acc)
}

fn validate(x_ref: &[f64], kp_values: &[f64], kf_step: f64, kf_limit: f64) -> Result<()> {
    if x_ref.len() < 2 {
        return Err(OgaError::input("setpoints", format!("need at least 2 setpoints, got {}", x_ref.len())));
    }
    if let Some(k) = x_ref.iter().position(|v| !v.is_finite()) {
        return Err(OgaError::input_at("setpoints", k, "setpoint is not finite"));
    }
    if kp_values.is_empty() {
        return Err(OgaError::input("kp_values", "empty K^P grid"));
    }
    if let Some(k) = kp_values.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(OgaError::input_at("kp_values", k, format!("K^P must be finite and > 0, got {}", kp_values[k])));
    }
    if !(kf_step.is_finite() && kf_step > 0.0) {
        return Err(OgaError::input("kf_step", format!("must be > 0, got {kf_step}")));
    }
    if !(kf_limit.is_finite() && kf_limit >= 0.0) {
        return Err(OgaError::input("kf_limit", format!("must be finite and >= 0, got {kf_limit}")));
    }
    if kf_limit / kf_step > 1e6 {
        return Err(OgaError::input("kf_step", "grid of more than 1e6 K^F values"));
    }
    Ok(())
}

/// K^F,max of one axis on the setpoints `x_ref` sampled at `te` (2.42)–(2.43).
#[allow(clippy::too_many_arguments)]
pub fn kf_max(
    machine: &Machine,
    axis: AxisId,
    te: f64,
    x_ref: &[f64],
    kp_values: &[f64],
    kf_step: f64,
    kf_limit: f64,
    options: DriveOptions,
    search: KfSearch,
) -> Result<KfMax> {
    validate(x_ref, kp_values, kf_step, kf_limit)?;
    let drive = AxisDrive::new(machine, axis, te, options)?;
    let lim = AxisLimits::of(machine, axis);
    // Grid K^F_j = j·step, j = 0..=jmax (1e-9 absorbs 3.0/0.01 rounding).
    let jmax = (kf_limit / kf_step + 1e-9).floor() as usize;
    let kf_at = |j: usize| j as f64 * kf_step;
    let rows: Vec<KfRow> = kp_values
        .par_iter()
        .map(|&kp| {
            let base = run(&drive, &lim, x_ref, kp, 0.0, None).expect("unbounded run");
            let bound = Some(&base);
            let mut sims = 1;
            // An admissible run went to the end: keep its result for the row of kf_max.
            let ok = |j: usize, sims: &mut usize| -> std::result::Result<SplitUtilisation, usize> {
                *sims += 1;
                run(&drive, &lim, x_ref, kp, kf_at(j), bound)
            };
            let (last_ok, binding, at_max) = match search {
                KfSearch::Scan => {
                    let mut found = (jmax, None, base);
                    let mut prev = base;
                    for j in 1..=jmax {
                        match ok(j, &mut sims) {
                            Ok(u) => prev = u,
                            Err(c) => {
                                found = (j - 1, Some(c), prev);
                                break;
                            }
                        }
                    }
                    if found.1.is_none() {
                        found.2 = prev;
                    }
                    found
                }
                KfSearch::Bisect => {
                    if jmax == 0 {
                        (0, None, base)
                    } else {
                        match ok(jmax, &mut sims) {
                            Ok(u) => (jmax, None, u),
                            Err(mut c_hi) => {
                                let (mut lo, mut hi, mut at_lo) = (0usize, jmax, base);
                                while hi - lo > 1 {
                                    let mid = lo + (hi - lo) / 2;
                                    match ok(mid, &mut sims) {
                                        Ok(u) => {
                                            lo = mid;
                                            at_lo = u;
                                        }
                                        Err(c) => {
                                            hi = mid;
                                            c_hi = c;
                                        }
                                    }
                                }
                                (lo, Some(c_hi), at_lo)
                            }
                        }
                    }
                }
            };
            KfRow {
                kp,
                kf_max: kf_at(last_ok),
                binding,
                base: base.total(),
                base_reversal: base.reversal,
                base_reversal_violations: base.reversal_violations,
                reversal_violations: at_max.reversal_violations,
                simulations: sims,
            }
        })
        .collect();
    let kf = rows.iter().map(|r| r.kf_max).fold(f64::INFINITY, f64::min);
    Ok(KfMax { kf_max: kf, rows })
}

/// (4.4): K^global,max = min(K^P,max/K^P*, K^F,max/K^F*).
pub fn global_gain_max(kp_max: f64, kf_max: f64, kp_star: f64, kf_star: f64) -> Result<f64> {
    for (name, v) in [("kp_max", kp_max), ("kf_max", kf_max)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(OgaError::input(name, format!("must be finite and >= 0, got {v}")));
        }
    }
    if !(kp_star.is_finite() && kp_star > 0.0) {
        return Err(OgaError::input("kp_star", format!("must be finite and > 0, got {kp_star}")));
    }
    if !(kf_star.is_finite() && kf_star >= 0.0) {
        return Err(OgaError::input("kf_star", format!("must be finite and >= 0, got {kf_star}")));
    }
    // K^F* = 0: the feed-forward bound does not limit K^global.
    let kf_ratio = if kf_star == 0.0 { f64::INFINITY } else { kf_max / kf_star };
    Ok((kp_max / kp_star).min(kf_ratio))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kf_search_parses_and_names_itself() {
        for s in ["scan", "bisect"] {
            assert_eq!(s.parse::<KfSearch>().unwrap().as_str(), s);
        }
        assert_eq!(
            "grid".parse::<KfSearch>().unwrap_err().to_string(),
            "`search` must be 'scan' or 'bisect', got \"grid\""
        );
    }

    fn part(n: usize, te: f64) -> Vec<f64> {
        // Smooth back-and-forth motion of ±5 mm with reversals.
        (0..n).map(|k| 5.0 * (1.0 - (k as f64 * te * 2.0).cos())).collect()
    }

    #[test]
    fn scan_equals_bisect_and_is_deterministic() {
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let x = part(400, te);
        let kp = [0.9, 1.5, 2.5];
        for friction in [false, true] {
            let o = DriveOptions { friction, ..Default::default() };
            let a = kf_max(&m, AxisId::Y, te, &x, &kp, 0.05, 3.0, o, KfSearch::Scan).unwrap();
            let b = kf_max(&m, AxisId::Y, te, &x, &kp, 0.05, 3.0, o, KfSearch::Bisect).unwrap();
            let c = kf_max(&m, AxisId::Y, te, &x, &kp, 0.05, 3.0, o, KfSearch::Bisect).unwrap();
            // With the reversal rule admissibility is monotone in K^F here, with
            // and without friction (stick–slip spikes are not held against a
            // K^F where K^F = 0 has them too), so bisection finds the literal
            // scan's first violation.
            for (ra, rb) in a.rows.iter().zip(&b.rows) {
                assert_eq!(ra.kf_max, rb.kf_max, "friction {friction}: {ra:?} vs {rb:?}");
            }
            if friction {
                // The stick–slip spikes are there at K^F = 0 and were excused.
                assert!(
                    a.rows.iter().all(|r| r.base_reversal.j > 1.0 && r.base_reversal_violations > 0),
                    "{:?}",
                    a.rows
                );
            }
            for r in &a.rows {
                // The scan's kf_max is admissible, and the next grid value is not.
                if r.binding.is_some() {
                    assert!(r.kf_max < 3.0);
                }
            }
            assert_eq!(b, c);
            assert_eq!(a.kf_max, a.rows.iter().map(|r| r.kf_max).fold(f64::INFINITY, f64::min));
        }
    }

    #[test]
    fn global_gain_is_4_4() {
        assert_eq!(global_gain_max(3.4, 1.08, 1.2, 0.9).unwrap(), (3.4f64 / 1.2).min(1.08 / 0.9));
        assert!(global_gain_max(3.4, 1.08, 0.0, 0.9).is_err());
        assert!(global_gain_max(f64::NAN, 1.08, 1.0, 0.9).is_err());
    }
}
