//! Stored trajectories of the optimiser and their windowed re-simulation.
//!
//! A gain change at instant k0 alters an axis only until its drive has
//! forgotten it. The drive is stable, so the perturbed state contracts onto
//! the stored one and — in floating point — becomes *bit-identical* to it
//! after a finite number of samples (measured on the thesis-like part: about
//! 150–300 samples at Te = 6 ms, see `OptimiseOutcome::memory`). From that
//! instant on the continuation is the stored trajectory itself, so the
//! re-simulation stops there and splices: windowed and full re-simulation
//! agree exactly (tolerance 0), not merely to rounding. If the states never
//! rejoin, the window runs to the end of the trajectory (still exact).
//!
//! The contour error is handled the same way: its matching state (the
//! reference segments of the last ε_L/ε_C match) rejoins the stored one once
//! the joints do, and only the window's per-sample terms are recomputed.

use crate::drive::{AxisDrive, CurrentStats, DriveState, Gains};

/// A whole-trajectory metric made of per-sample terms that depend on the
/// sample's joints and a small matching state (the contour estimate's).
pub trait SampleMetric: Sync {
    type State: Copy + Send + Sync;
    /// State before sample 0.
    fn start(&self) -> Self::State;
    /// Signed error of the joint pose `q` of the next sample (mm); advances the state.
    fn error(&self, st: &mut Self::State, q: &[f64; 5]) -> f64;
    /// True when two states give the same errors for the same future joints.
    fn same(&self, a: &Self::State, b: &Self::State) -> bool;
}

/// Bitwise equality of two drive states (f64 `==` would equate 0.0 and −0.0).
#[inline]
pub fn same_state(a: &DriveState, b: &DriveState) -> bool {
    a.x.to_bits() == b.x.to_bits()
        && a.omega.to_bits() == b.omega.to_bits()
        && a.i.to_bits() == b.i.to_bits()
        && a.vel_int.to_bits() == b.vel_int.to_bits()
        && a.cur_int.to_bits() == b.cur_int.to_bits()
        && a.u_prev.to_bits() == b.u_prev.to_bits()
        && a.ref_prev.to_bits() == b.ref_prev.to_bits()
        && a.stuck == b.stuck
        // the delayed speed actual values (velocity-PI feedback dead time) are
        // state too: without them a rejoin could be declared one sample early
        && a.speed_slot == b.speed_slot
        && a.speed_history.iter().zip(&b.speed_history).all(|(p, q)| p.to_bits() == q.to_bits())
}

/// Two drive states that differ by at most `atol` in every continuous
/// component (in its own unit: mm or deg, rad/s, A, V) and not at all in
/// the discrete ones. The screening window of a trial stops there: what is
/// left of the perturbation is below anything the metric or the rule can
/// resolve, except at a stick–slip bifurcation, which the exact re-check of
/// an accepted move catches.
#[inline]
pub fn close_state(a: &DriveState, b: &DriveState, atol: f64) -> bool {
    let near = |p: f64, q: f64| (p - q).abs() <= atol;
    a.stuck == b.stuck
        && a.speed_slot == b.speed_slot
        && a.ref_prev.to_bits() == b.ref_prev.to_bits()
        && near(a.x, b.x)
        && near(a.omega, b.omega)
        && near(a.i, b.i)
        && near(a.vel_int, b.vel_int)
        && near(a.cur_int, b.cur_int)
        && near(a.u_prev, b.u_prev)
        && a.speed_history.iter().zip(&b.speed_history).all(|(p, q)| near(*p, *q))
}

/// Samples start+1.. of a track (positions, statistics, states), as
/// [`AxisTrack::splice`] takes them.
#[derive(Debug, Clone, Default)]
pub struct TrackWindow {
    pub x: Vec<f64>,
    pub stats: Vec<CurrentStats>,
    pub states: Vec<DriveState>,
}

/// How a re-simulated window ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowEnd {
    /// The state rejoined the stored one at this sample (n: never).
    Rejoined(usize),
    /// The stop test held at this sample.
    Stopped(usize),
}

/// One axis's stored trajectory for the current schedule.
#[derive(Debug, Clone)]
pub struct AxisTrack {
    /// State before computing instant k (`states[k].x` = x_k).
    pub states: Vec<DriveState>,
    pub x: Vec<f64>,
    /// Current statistics of the interval ((k−1)Te, kTe] (zero at k = 0).
    pub stats: Vec<CurrentStats>,
}

impl AxisTrack {
    /// Full simulation from rest at the first setpoint (bit-identical to
    /// `drive::simulate_axis` with the same schedule).
    pub fn simulate(drive: &AxisDrive, x_ref: &[f64], sched: &[Gains]) -> AxisTrack {
        let n = x_ref.len();
        let st0 = drive.rest_state(x_ref[0]);
        let mut t = AxisTrack { states: vec![st0; n], x: vec![st0.x; n], stats: vec![CurrentStats::default(); n] };
        let mut st = st0;
        for k in 0..n - 1 {
            let mut s = CurrentStats::default();
            drive.step(&mut st, x_ref[k], sched[k], &mut s);
            t.states[k + 1] = st;
            t.x[k + 1] = st.x;
            t.stats[k + 1] = s;
        }
        t
    }

    /// Re-simulates from instant `start` with `gains[i]` at instant start + i
    /// for i < gains.len(), then the stored schedule `sched`, and stops at the
    /// first instant k ≥ start + gains.len() whose state is bit-identical to the
    /// stored one, and returns k; from k on the trajectory is the stored one.
    /// If the states never rejoin, returns n (the whole rest has changed).
    /// Writes x, the statistics (and the states when given) of samples
    /// start+1..=min(k, n − 1) into `x[i − start − 1]` etc.
    /// `screen` > 0 stops instead at the first such k whose state is within
    /// `screen` of the stored one ([`close_state`]): an approximate window.
    #[allow(clippy::too_many_arguments)]
    pub fn window(
        &self,
        drive: &AxisDrive,
        x_ref: &[f64],
        sched: &[Gains],
        start: usize,
        gains: &[Gains],
        x: &mut Vec<f64>,
        stats: &mut Vec<CurrentStats>,
        states: Option<&mut Vec<DriveState>>,
        screen: f64,
    ) -> usize {
        match self.window_until(drive, x_ref, sched, start, gains, x, stats, states, screen, |_, _, _| false) {
            WindowEnd::Rejoined(end) => end,
            WindowEnd::Stopped(_) => unreachable!("the window never stops early without a stop test"),
        }
    }

    /// [`AxisTrack::window`] that calls `stop(k, x, stats)` once sample k's
    /// position and statistics are the last entries of `x` and `stats`, and
    /// ends the window at the first k for which it returns true.
    #[allow(clippy::too_many_arguments)]
    pub fn window_until(
        &self,
        drive: &AxisDrive,
        x_ref: &[f64],
        sched: &[Gains],
        start: usize,
        gains: &[Gains],
        x: &mut Vec<f64>,
        stats: &mut Vec<CurrentStats>,
        mut states: Option<&mut Vec<DriveState>>,
        screen: f64,
        mut stop: impl FnMut(usize, &[f64], &[CurrentStats]) -> bool,
    ) -> WindowEnd {
        let n = x_ref.len();
        let gain_end = start + gains.len();
        x.clear();
        stats.clear();
        if let Some(s) = states.as_deref_mut() {
            s.clear();
        }
        let mut st = self.states[start];
        for k in start..n - 1 {
            let g = if k < gain_end { gains[k - start] } else { sched[k] };
            let mut s = CurrentStats::default();
            drive.step(&mut st, x_ref[k], g, &mut s);
            x.push(st.x);
            stats.push(s);
            if let Some(v) = states.as_deref_mut() {
                v.push(st);
            }
            if stop(k + 1, x, stats) {
                return WindowEnd::Stopped(k + 1);
            }
            if k + 1 >= gain_end {
                let stored = &self.states[k + 1];
                let done = if screen > 0.0 { close_state(&st, stored, screen) } else { same_state(&st, stored) };
                if done {
                    return WindowEnd::Rejoined(k + 1);
                }
            }
        }
        WindowEnd::Rejoined(n)
    }

    /// Writes a window computed by [`AxisTrack::window`] (with states) into
    /// the track; `saved` (when given) receives the overwritten samples, for
    /// another `splice` that puts them back.
    pub fn splice(
        &mut self,
        start: usize,
        x: &[f64],
        stats: &[CurrentStats],
        states: &[DriveState],
        saved: Option<&mut TrackWindow>,
    ) {
        if let Some(w) = saved {
            let r = start + 1..start + 1 + x.len();
            w.x.clear();
            w.x.extend_from_slice(&self.x[r.clone()]);
            w.stats.clear();
            w.stats.extend_from_slice(&self.stats[r.clone()]);
            w.states.clear();
            w.states.extend_from_slice(&self.states[r]);
        }
        for i in 0..x.len() {
            self.x[start + 1 + i] = x[i];
            self.stats[start + 1 + i] = stats[i];
            self.states[start + 1 + i] = states[i];
        }
    }
}

/// Per-sample metric terms of the current trajectory.
#[derive(Debug, Clone)]
pub struct TermTrack<S> {
    /// Matching state before sample k (n + 1 entries).
    pub states: Vec<S>,
    /// The term of sample k: |ε| or ε².
    pub terms: Vec<f64>,
    /// cum[k] = Σ_{i<k} terms[i], summed in sample order (n + 1 entries), so
    /// that cum[n] / n is bit for bit the metric of a full evaluation.
    pub cum: Vec<f64>,
}

/// Which per-sample term the metric averages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Term {
    /// Mean |ε_C| (3.4).
    MeanAbs,
    /// Mean ε_C² (the Σ ε² of (2.23) over the whole trajectory, divided by N).
    MeanSquare,
}

impl Term {
    pub fn as_str(self) -> &'static str {
        match self {
            Term::MeanAbs => "mean_abs",
            Term::MeanSquare => "mean_square",
        }
    }

    #[inline]
    pub fn of(self, e: f64) -> f64 {
        match self {
            Term::MeanAbs => e.abs(),
            Term::MeanSquare => e * e,
        }
    }
}

impl std::str::FromStr for Term {
    type Err = crate::errors::OgaError;
    fn from_str(s: &str) -> crate::errors::Result<Term> {
        [Term::MeanAbs, Term::MeanSquare].into_iter().find(|t| t.as_str() == s).ok_or_else(|| {
            crate::errors::OgaError::input("objective", format!("must be \"mean_abs\" or \"mean_square\", got {s:?}"))
        })
    }
}

impl<S: Copy> TermTrack<S> {
    pub fn evaluate<M: SampleMetric<State = S>>(
        metric: &M,
        term: Term,
        joints: impl Fn(usize) -> [f64; 5],
        n: usize,
    ) -> TermTrack<S> {
        let mut st = metric.start();
        let mut t = TermTrack {
            states: Vec::with_capacity(n + 1),
            terms: Vec::with_capacity(n),
            cum: Vec::with_capacity(n + 1),
        };
        let mut sum = 0.0;
        t.cum.push(sum);
        for k in 0..n {
            t.states.push(st);
            let v = term.of(metric.error(&mut st, &joints(k)));
            t.terms.push(v);
            sum += v;
            t.cum.push(sum);
        }
        t.states.push(st);
        t
    }

    /// Change of Σ terms when samples `k0..` take the joints `joints(k)`,
    /// which equal the stored ones from `changed_end` on: recomputes until the
    /// matching state rejoins the stored one at or after `changed_end`.
    /// Returns (Δ Σ, end of the recomputed range).
    pub fn window<M: SampleMetric<State = S>>(
        &self,
        metric: &M,
        term: Term,
        k0: usize,
        changed_end: usize,
        joints: impl Fn(usize) -> [f64; 5],
    ) -> (f64, usize) {
        let n = self.terms.len();
        let mut st = self.states[k0];
        let mut delta = 0.0;
        for k in k0..n {
            let v = term.of(metric.error(&mut st, &joints(k)));
            delta += v - self.terms[k];
            if k + 1 >= changed_end && metric.same(&st, &self.states[k + 1]) {
                return (delta, k + 1);
            }
        }
        (delta, n)
    }

    /// [`TermTrack::window`] that stores the new states and terms and updates
    /// the running sums; returns the end of the recomputed range.
    /// `saved` (when given) receives the overwritten (term k, state k + 1)
    /// of every recomputed sample, in order, for [`TermTrack::undo`].
    pub fn apply<M: SampleMetric<State = S>>(
        &mut self,
        metric: &M,
        term: Term,
        k0: usize,
        changed_end: usize,
        joints: impl Fn(usize) -> [f64; 5],
        mut saved: Option<&mut Vec<(f64, S)>>,
    ) -> usize {
        let n = self.terms.len();
        let mut st = self.states[k0];
        let mut end = n;
        if let Some(v) = saved.as_deref_mut() {
            v.clear();
        }
        for k in k0..n {
            if let Some(v) = saved.as_deref_mut() {
                v.push((self.terms[k], self.states[k + 1]));
            }
            self.terms[k] = term.of(metric.error(&mut st, &joints(k)));
            let rejoined = k + 1 >= changed_end && metric.same(&st, &self.states[k + 1]);
            // Stored even when rejoined: the fields that differ are outputs of
            // the match (not inputs of the next one), and the new ones are true.
            self.states[k + 1] = st;
            if rejoined {
                end = k + 1;
                break;
            }
        }
        self.resum(k0);
        end
    }

    /// Puts back what [`TermTrack::apply`] from `k0` overwrote (its `saved`
    /// list); the running sums are re-summed in the same order, so they are
    /// bit for bit the ones before the apply.
    pub fn undo(&mut self, k0: usize, saved: &[(f64, S)]) {
        for (i, &(t, st)) in saved.iter().enumerate() {
            self.terms[k0 + i] = t;
            self.states[k0 + i + 1] = st;
        }
        self.resum(k0);
    }

    /// Recomputes the running sums from sample `k0` on.
    pub fn resum(&mut self, k0: usize) {
        let mut sum = self.cum[k0];
        for k in k0..self.terms.len() {
            sum += self.terms[k];
            self.cum[k + 1] = sum;
        }
    }

    pub fn total(&self) -> f64 {
        *self.cum.last().unwrap_or(&0.0)
    }
}
