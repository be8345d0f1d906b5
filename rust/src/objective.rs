//! The searches' objective: contour error of joint trajectories, through the
//! machine's FKT and the contact-point estimate of `contour` — the very
//! function (`ContourReference::step_cc`) that the reported metric uses.
//! Samples where the reference does not cut (rapids, retracts) count 0, and
//! an estimate beyond what the cutter can produce counts as that bound
//! (`ContourReference::objective_eps`, module `contour::cutter_bound`).

use crate::best_fixed::PathMetric;
use crate::contour::{ActualState, ContourReference};
use crate::kinematics::{fkt_one, fkt_sin_cos, joint_sin_cos};
use crate::machine::Kinematics;
use crate::oga::HorizonCost;
use crate::optimise::SampleMetric;
use crate::tool::{norm, scale};

pub struct ContourObjective<'a> {
    kin: &'a Kinematics,
    reference: &'a ContourReference,
    /// Joint pose of sample 0 (the common rest pose).
    q0: [f64; 5],
}

impl<'a> ContourObjective<'a> {
    pub fn new(kin: &'a Kinematics, reference: &'a ContourReference, q0: [f64; 5]) -> Self {
        ContourObjective { kin, reference, q0 }
    }

    #[inline]
    fn eps(&self, st: &mut ActualState, q: &[f64; 5]) -> f64 {
        self.eps_of_pose(st, fkt_one(self.kin, q))
    }

    /// `eps` of a pose whose rotary joints are given as (sin, cos): the same bits.
    #[inline]
    fn eps_sin_cos(&self, st: &mut ActualState, q: &[f64; 5], sc: [(f64, f64); 2]) -> f64 {
        self.eps_of_pose(st, fkt_sin_cos(self.kin, q, sc))
    }

    #[inline(always)]
    fn eps_of_pose(&self, st: &mut ActualState, p: [f64; 6]) -> f64 {
        // Normalised exactly as the metric's `read_pose` does, so the search
        // sees bit for bit the error the report shows.
        let u = [p[3], p[4], p[5]];
        let u = scale(u, 1.0 / norm(u));
        let cl = [p[0], p[1], p[2]];
        let k = st.k;
        let e = self.reference.step_cc(st, cl, u).0;
        self.reference.objective_eps(k, st, cl, u, e)
    }
}

impl HorizonCost for ContourObjective<'_> {
    type State = ActualState;

    fn initial(&self) -> ActualState {
        let mut st = self.reference.initial_state(0);
        self.eps(&mut st, &self.q0);
        st
    }

    fn cost(&self, state: &ActualState, q: &[[f64; 5]]) -> f64 {
        let mut st = *state;
        q.iter().map(|p| self.eps(&mut st, p).powi(2)).sum()
    }

    fn advance(&self, state: &mut ActualState, q: [f64; 5]) {
        self.eps(state, &q);
    }

    fn cost_bounded(&self, state: &ActualState, q: &[[f64; 5]], limit: f64) -> f64 {
        // fkt_one is fkt_sin_cos of these sines: the same bits.
        self.cost_bounded_points(state, q.len(), |i| (q[i], [joint_sin_cos(q[i][3]), joint_sin_cos(q[i][4])]), limit)
    }

    fn cost_bounded_points(
        &self,
        state: &ActualState,
        len: usize,
        point: impl Fn(usize) -> ([f64; 5], [(f64, f64); 2]),
        limit: f64,
    ) -> f64 {
        let mut st = *state;
        let mut sum = 0.0;
        for i in 0..len {
            let (q, sc) = point(i);
            sum += self.eps_sin_cos(&mut st, &q, sc).powi(2);
            if sum > limit {
                return sum;
            }
        }
        sum
    }

    fn errors(&self, state: &ActualState, q: &[[f64; 5]]) -> Option<Vec<f64>> {
        let mut st = *state;
        Some(q.iter().map(|p| self.eps(&mut st, p)).collect())
    }
}

/// Mean |ε_C| (3.4) over a whole trajectory (samples 0..N).
impl PathMetric for ContourObjective<'_> {
    fn metric(&self, q: &[[f64; 5]]) -> f64 {
        let mut st = self.reference.initial_state(0);
        let s: f64 = q.iter().map(|p| self.eps(&mut st, p).abs()).sum();
        s / q.len() as f64
    }

    fn metric_bounded(&self, q: &[[f64; 5]], limit: f64) -> f64 {
        let mut st = self.reference.initial_state(0);
        let n = q.len() as f64;
        let cap = limit * n;
        let mut s = 0.0;
        for p in q {
            s += self.eps(&mut st, p).abs();
            if s > cap {
                return s / n;
            }
        }
        s / n
    }
}

/// Per-sample ε_C for the whole-trajectory optimiser's incremental metric:
/// the same `eps` as above, so Σ|ε|/N over the samples is bit for bit
/// [`PathMetric::metric`].
impl SampleMetric for ContourObjective<'_> {
    type State = ActualState;

    fn start(&self) -> ActualState {
        self.reference.initial_state(0)
    }

    fn error(&self, st: &mut ActualState, q: &[f64; 5]) -> f64 {
        self.eps(st, q)
    }

    /// The next match reads only the sample index and the two segments (the
    /// foot parameters are outputs); states compared here have all seen sample 0.
    fn same(&self, a: &ActualState, b: &ActualState) -> bool {
        a.k == b.k && a.seg_l == b.seg_l && a.seg_c == b.seg_c
    }
}
