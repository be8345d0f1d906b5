//! Actual contact points (module docs of `contour`, "Actual contact
//! points"): the ε_L foot-point tracker on the reference C_L polyline, the
//! actual C_C by (1.9)/(1.16) with the reference feed at that foot point, and
//! its ε_C match, signed by (1.21). `step_cc` is the one function the metric
//! and the searches share.

use super::estimator::NAN3;
use super::polyline::Match;
use super::tangent::nlerp_exact;
use super::ContourReference;
use crate::tool::{add, axpy, dot, sub, unit, V3};

/// State of the actual path after some samples: small and `Copy`, so that a
/// search snapshots it at instant k and evaluates every candidate from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActualState {
    /// Index of the next sample.
    pub k: usize,
    /// Reference segment of the last ε_C match and its foot parameter.
    pub seg_c: u32,
    pub lam_c: f64,
    pub seg_l: u32,
    pub lam_l: f64,
    /// No sample matched yet: the first match scans the window.
    pub(super) fresh: bool,
}

impl ActualState {
    pub fn segment(&self) -> usize {
        self.seg_c as usize
    }
}

impl ContourReference {
    /// A fresh actual state for sample 0, tracking from segment `segment`.
    pub fn initial_state(&self, segment: usize) -> ActualState {
        self.initial_state_at(0, segment)
    }

    /// A fresh actual state for sample `k`, tracking from segment `segment` (a
    /// polyline segment index; see `vertex_of_sample`). Its first match scans
    /// the whole reference window (the segment only breaks ties).
    pub fn initial_state_at(&self, k: usize, segment: usize) -> ActualState {
        let seg = segment.min(self.n_vertices() - 2) as u32;
        ActualState { k, seg_c: seg, lam_c: 0.0, seg_l: seg, lam_l: 0.0, fresh: true }
    }

    /// Segment range of the reference window (2.21)–(2.22) for sample k.
    #[inline(always)]
    pub(super) fn window(&self, k: usize) -> (usize, usize) {
        let ns = self.vertex_of_sample.len();
        let k = k.min(ns - 1);
        let lo_s = k.saturating_sub(self.opts.window_back);
        let hi_s = (k + self.opts.window_ahead).min(ns - 1);
        let nseg = self.n_vertices() - 1;
        let lo = (self.vertex_of_sample[lo_s] as usize).min(nseg - 1);
        let hi = (self.vertex_of_sample[hi_s] as usize).saturating_sub(1).clamp(lo, nseg - 1);
        (lo, hi)
    }

    /// The actual contact point of (C_L, u) whose ε_L foot point is at λ on
    /// reference segment j: (1.9) with n from (1.16) for the actual tool axis and
    /// the reference feed interpolated at the foot point (see the module docs).
    #[inline(always)]
    fn actual_cc(&self, j: usize, lam: f64, cl: V3, u: V3) -> V3 {
        let lam = self.feed_param(j, lam);
        if let Some(c) = self.cc_interpolated_feed(j, lam, cl, u) {
            return c;
        }
        let f = nlerp_exact(self.f[j], self.f[j + 1], lam);
        if let Some(d) = self.pose.normal(u, f).and_then(|n| self.tool.cc_offset(u, n)) {
            return add(cl, d);
        }
        // u ∥ f: no normal from this feed; the reference normal at the foot point
        let n = nlerp_exact(self.n[j], self.n[j + 1], lam);
        match self.tool.cc_offset(u, n) {
            Some(d) => add(cl, d),
            None => NAN3,
        }
    }

    /// Where on segment j the feed is interpolated for a foot point at λ.
    #[inline(always)]
    fn feed_param(&self, j: usize, lam: f64) -> f64 {
        // Within `min_step` of a vertex the feed is the vertex's own: reference
        // standstill samples (closer than that) were merged into it, and a short
        // segment at a corner would otherwise turn the feed by a sizeable part
        // of the corner angle for a sub-µm offset. Linear in between (continuous).
        let len = self.cl_line.seg_len(j);
        let m = self.opts.min_step;
        if len > 2.0 * m {
            ((lam * len - m) / (len - 2.0 * m)).clamp(0.0, 1.0)
        } else if lam < 0.5 {
            0.0
        } else {
            1.0
        }
    }

    /// C_C by (1.9) with n from (1.17) for θn = 0 and the feed interpolated at
    /// `lam` on segment j (`None` with yaw, or when that gives no normal).
    #[inline(always)]
    fn cc_interpolated_feed(&self, j: usize, lam: f64, cl: V3, u: V3) -> Option<V3> {
        if !self.pose.yaw_free() {
            return None;
        }
        // (1.17) with the interpolated feed F unnormalised: n ∝ u − (u·F)F/|F|²
        // is the same normal as from F/|F|, one division instead of a square
        // root and a division on the sample's critical path (ε_L match →
        // C_C → ε_C match), ~10 % of the batch's time. At λ = 0 or 1, F is the
        // vertex's feed itself (C_C within rounding of the reference's).
        let (fa, fb) = (self.f[j], self.f[j + 1]);
        let big = if lam <= 0.0 {
            fa
        } else if lam >= 1.0 {
            fb
        } else {
            axpy(fa, lam, sub(fb, fa))
        };
        let q = dot(big, big);
        if q > 1e-200 {
            if let Some(d) = unit(axpy(u, -dot(u, big) / q, big), 1e-12).and_then(|n| self.tool.cc_offset(u, n)) {
                return Some(add(cl, d));
            }
        }
        None
    }

    /// ε_L match of one actual C_L (the first stage of a sample: it depends on
    /// the state and C_L only, not on u or C_C). Advances the state's sample
    /// index and ε_L segment; returns the match and the sample's window.
    #[inline(always)]
    pub(super) fn match_l(&self, st: &mut ActualState, cl: V3) -> (Match, (usize, usize)) {
        let (lo, hi) = self.window(st.k);
        let ml = if st.fresh {
            self.cl_line.scan(st.seg_l as usize, lo, hi, cl)
        } else {
            // second seed: the segment leaving the reference vertex of this sample
            let ns = self.vertex_of_sample.len();
            let vk = self.vertex_of_sample[st.k.min(ns - 1)] as usize;
            self.cl_line.track(st.seg_l as usize, vk, lo, hi, cl)
        };
        st.seg_l = ml.j as u32;
        st.lam_l = ml.lam;
        st.fresh = false;
        st.k += 1;
        (ml, (lo, hi))
    }

    /// The rest of a sample given its ε_L match: the actual C_C and its ε_C
    /// match (from the ε_L segment: same vertex numbering). Depends on nothing
    /// carried from sample to sample, which is why the block loops below run it
    /// as a separate pass: consecutive samples' long arithmetic chains (three
    /// divisions and two square roots) then overlap instead of queuing behind
    /// each sample's tracker branches.
    #[inline(always)]
    pub(super) fn match_c(&self, ml: &Match, win: (usize, usize), cl: V3, u: V3) -> (V3, Match) {
        let cc = self.actual_cc(ml.j, ml.lam, cl, u);
        let mc = self.cc_line.track(ml.j, ml.j, win.0, win.1, cc);
        (cc, mc)
    }

    /// The matches of one actual sample: (ε_L match of C_L, actual C_C, ε_C match
    /// of C_C). Updates the state.
    #[inline(always)]
    fn match_sample(&self, st: &mut ActualState, cl: V3, u: V3) -> (Match, V3, Match) {
        let (ml, win) = self.match_l(st, cl);
        let (cc, mc) = self.match_c(&ml, win, cl, u);
        st.seg_c = mc.j as u32;
        st.lam_c = mc.lam;
        (ml, cc, mc)
    }

    /// Signed ε_C (1.21) of the ε_C match.
    #[inline(always)]
    pub(super) fn signed(&self, m: &Match) -> f64 {
        // (1.21) with the normal interpolated at the foot point; normalising it
        // would not change the sign
        let (j, e) = (m.j, m.e);
        let nf = axpy(self.n[j], m.lam, sub(self.n[j + 1], self.n[j]));
        let d = m.d2.sqrt(); // = norm(e): d2 is dot(e, e)
        if dot(nf, e) < 0.0 {
            -d
        } else {
            d
        }
    }

    /// ε_C part of one actual sample (the function the searches call). Updates
    /// the state; returns (signed ε_C, actual C_C, segment).
    #[inline(always)]
    pub fn step_cc(&self, st: &mut ActualState, cl: V3, u: V3) -> (f64, V3, usize) {
        let (_, cc, mc) = self.match_sample(st, cl, u);
        (self.signed(&mc), cc, mc.j)
    }
}
