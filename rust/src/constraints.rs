//! Kinematic and current constraints on simulated responses (thesis
//! §2.3.4, (2.29)–(2.38)), as normalised utilisation (1.0 = at the limit),
//! and the one rule for instants where the reference itself is infeasible.
//!
//! Kinematics use the backward differences (2.30) of the actual positions,
//! with the already simulated history before a horizon. Currents use the
//! per-interval statistics of the drive at the current-loop rate: |I| against
//! f(V_m)/K_t (2.36) and |ΔI| against k_I·I^n (2.38).

use crate::drive::CurrentStats;
use crate::errors::{OgaError, Result};
use crate::machine::{AxisId, Machine};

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
        AxisLimits { v_max: a.v_max_internal(), a_max: a.a_max_internal(), j_max: a.j_max_internal(), di_max: a.current_increment_limit() }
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
        Utilisation { v: self.v.max(o.v), a: self.a.max(o.a), j: self.j.max(o.j), i: self.i.max(o.i), di: self.di.max(o.di) }
    }
}

/// Positions before a window, needed by (2.30): `[x_{k−2}, x_{k−1}, x_k]`
/// where x_k is the last sample before the window.
pub type History = [f64; 3];

/// Utilisation of the predicted positions `x[0..]` (samples k+1, k+2, …)
/// following `history`, with their current statistics.
pub fn window_utilisation(lim: &AxisLimits, te: f64, history: History, x: &[f64], stats: &[CurrentStats]) -> Utilisation {
    let [mut x2, mut x1, mut x0] = history;
    let mut u = Utilisation::default();
    let (iv, ia, ij) = (1.0 / (lim.v_max * te), 1.0 / (lim.a_max * te * te), 1.0 / (lim.j_max * te * te * te));
    for (k, &xn) in x.iter().enumerate() {
        // te^n·v, te^2·a, te^3·j from the position differences of (2.30).
        let d1 = xn - x0;
        let d2 = xn - 2.0 * x0 + x1;
        let d3 = xn - 3.0 * x0 + 3.0 * x1 - x2;
        u.v = u.v.max(d1.abs() * iv);
        u.a = u.a.max(d2.abs() * ia);
        u.j = u.j.max(d3.abs() * ij);
        let s = &stats[k];
        u.i = u.i.max(s.i_util_max);
        u.di = u.di.max(s.di_abs_max / lim.di_max);
        x2 = x1;
        x1 = x0;
        x0 = xn;
    }
    u
}

/// The relative-feasibility rule (ARCHITECTURE.md): a candidate is admissible
/// when, for each constraint, it stays within the limit, or — where even
/// holding the current gains violates that constraint (stick–slip at
/// reversals does this) — it violates no more than holding does.
/// `tol` is a relative slack for rounding (1e-9 is plenty).
pub fn admissible(candidate: &Utilisation, holding: &Utilisation, tol: f64) -> bool {
    let c = candidate.as_array();
    let h = holding.as_array();
    (0..5).all(|i| c[i] <= h[i].max(1.0) * (1.0 + tol))
}

/// Per-sample utilisation of a whole response (for reports): one row per
/// sample, columns v, a, j, i, di.
pub fn per_sample_utilisation(lim: &AxisLimits, te: f64, x: &[f64], i_util: &[f64], di_abs: &[f64]) -> Result<Vec<[f64; 5]>> {
    if i_util.len() != x.len() || di_abs.len() != x.len() {
        return Err(OgaError::input("response", "position and current columns differ in length"));
    }
    let mut out = Vec::with_capacity(x.len());
    let hist0 = x.first().copied().unwrap_or(0.0);
    let (mut x2, mut x1, mut x0) = (hist0, hist0, hist0);
    for k in 0..x.len() {
        let xn = x[k];
        let (d1, d2, d3) = if k == 0 { (0.0, 0.0, 0.0) } else { (xn - x0, xn - 2.0 * x0 + x1, xn - 3.0 * x0 + 3.0 * x1 - x2) };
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
    fn per_sample_equals_window() {
        let lim = AxisLimits { v_max: 10.0, a_max: 100.0, j_max: 1000.0, di_max: 0.5 };
        let x: Vec<f64> = (0..40).map(|k| (k as f64 * 0.1).sin()).collect();
        let iu = vec![0.2; 40];
        let di = vec![0.1; 40];
        let rows = per_sample_utilisation(&lim, 0.006, &x, &iu, &di).unwrap();
        let stats: Vec<CurrentStats> = (0..37).map(|_| CurrentStats { i_abs_max: 0.0, di_abs_max: 0.1, i_util_max: 0.2 }).collect();
        let w = window_utilisation(&lim, 0.006, [x[0], x[1], x[2]], &x[3..], &stats);
        let worst_j = rows[3..].iter().map(|r| r[2]).fold(0.0, f64::max);
        assert_eq!(w.j, worst_j);
    }
}
