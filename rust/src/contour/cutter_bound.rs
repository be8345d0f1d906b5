//! The contour error a cutter can produce, and the samples that do not cut.
//!
//! A ball tool's cutting surface is a sphere of radius r about its centre
//! C_B = C_L + r·u: wherever the actual tool touches, that point is within
//! |C_B^a − C_B^r| of a point of the reference tool's sphere, so the true
//! contour error of a ball tool never exceeds the distance of the actual ball
//! centre from the reference ball-centre path. The estimated ε_C can: at
//! corners, exact stops and reorientations the estimated contact point of
//! (1.9)/(1.16) jumps with the feed direction (seen: 8.3 mm where the tip was
//! 0.107 mm off). `cutter_bound` is that distance (to the reference
//! ball-centre polyline, on the segments next to the sample's ε_L foot point)
//! plus [`CUTTER_BOUND_TOLERANCE`]; a sample whose |ε_C| exceeds it is
//! *flagged*: the report counts it and the objective takes the bound instead
//! of the estimate (the most the cutter can have produced there).
//!
//! Samples whose reference motion is not "feed" (rapids, retracts; set by
//! `set_cutting`) count nothing in the objective.

use super::{ActualState, ContourReference};
use crate::errors::{OgaError, Result};
use crate::tool::{axpy, dot, norm, sub, Tool, V3};

/// Allowance of the estimate over the ball-centre displacement, mm (the
/// contact points of the reference are estimated, the polylines are chords).
pub const CUTTER_BOUND_TOLERANCE: f64 = 1e-3;

/// Segments either side of the ε_L foot segment searched for the nearest
/// reference ball centre.
const NEAR: usize = 3;

/// Margin of the skip test in [`ContourReference::cutter_bound_at`], mm: far
/// above the rounding of the distances there (≲ 1e-12 mm for coordinates up to
/// 10 m), so a skipped segment's computed distance always exceeds the best.
const SKIP_MARGIN: f64 = 1e-6;

/// One segment of the reference ball-centre polyline, precomputed: its start
/// `a`, its vector `d` and `dd = d·d` (the operands of the point-to-segment
/// distance, so the distance below has the bits of computing them per call),
/// and its midpoint and half length (every point of the segment is within
/// `half` of `mid`: the skip test).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct BallSegment {
    a: V3,
    d: V3,
    dd: f64,
    mid: V3,
    half: f64,
}

impl BallSegment {
    fn new(a: V3, b: V3) -> BallSegment {
        let d = sub(b, a);
        let dd = dot(d, d);
        BallSegment { a, d, dd, mid: axpy(a, 0.5, d), half: 0.5 * dd.sqrt() }
    }

    /// Is every point of the segment farther from `p` than `reach`? By the
    /// triangle inequality, when |p − mid| > reach + half.
    #[inline(always)]
    fn beyond(&self, p: V3, reach: f64) -> bool {
        let m = sub(p, self.mid);
        let r = reach + self.half;
        dot(m, m) > r * r
    }

    /// Squared distance of `p` from the segment (clamped foot point).
    #[inline(always)]
    fn dist2(&self, p: V3) -> f64 {
        let lam = if self.dd > 0.0 { (dot(sub(p, self.a), self.d) / self.dd).clamp(0.0, 1.0) } else { 0.0 };
        let e = sub(p, axpy(self.a, lam, self.d));
        dot(e, e)
    }
}

/// The reference ball-centre polyline C_L + r·u per vertex, as segments
/// (one point when the path has one vertex); empty for other tools.
pub(super) fn ball_segments(tool: Tool, cl: &[V3], u: &[V3]) -> Vec<BallSegment> {
    let Tool::Ball { r } = tool else { return Vec::new() };
    let centre = |v: usize| axpy(cl[v], r, u[v]);
    match cl.len() {
        0 => Vec::new(),
        1 => vec![BallSegment::new(centre(0), centre(0))],
        n => (0..n - 1).map(|j| BallSegment::new(centre(j), centre(j + 1))).collect(),
    }
}

impl ContourReference {
    /// Marks the reference samples that cut (one per sample; false for
    /// rapids and retracts).
    pub fn set_cutting(&mut self, cutting: Vec<bool>) -> Result<()> {
        if cutting.len() != self.n_samples() {
            return Err(OgaError::input(
                "cutting",
                format!("has {} values for {} reference samples", cutting.len(), self.n_samples()),
            ));
        }
        self.cutting = if cutting.iter().all(|&c| c) { Vec::new() } else { cutting };
        Ok(())
    }

    /// Does reference sample `k` cut?
    #[inline]
    pub fn is_cutting(&self, k: usize) -> bool {
        self.cutting.get(k).copied().unwrap_or(true)
    }

    /// Number of reference samples that do not cut.
    pub fn n_non_cutting(&self) -> usize {
        self.cutting.iter().filter(|&&c| !c).count()
    }

    /// Ball tools: distance of the actual ball centre from the reference
    /// ball-centre polyline near the ε_L foot segment `seg_l`, plus the
    /// tolerance (mm). None for toric and flat tools.
    #[inline]
    pub fn cutter_bound_at(&self, seg_l: usize, cl: V3, u: V3) -> Option<f64> {
        let Tool::Ball { r } = self.tool else { return None };
        let p = axpy(cl, r, u);
        let nseg = self.cl_line.pts().len().saturating_sub(1);
        if nseg == 0 {
            let c = self.ball_segments[0].a;
            return Some(norm(sub(p, c)) + CUTTER_BOUND_TOLERANCE);
        }
        let lo = seg_l.saturating_sub(NEAR);
        let hi = (seg_l + NEAR).min(nseg - 1);
        // The smallest squared distance, one square root: the square root is
        // monotone and correctly rounded, so this is the least of the
        // segments' distances to the bit. The foot segment (nearly always the
        // nearest) goes first; a segment wholly farther than the best so far
        // plus SKIP_MARGIN cannot lower the minimum and is skipped, so the
        // result has the bits of scanning them all (the samples of a smooth
        // path skip the segments two and three away).
        let first = seg_l.clamp(lo, hi);
        let mut best = f64::INFINITY.min(self.ball_segments[first].dist2(p));
        let mut reach = best.sqrt() + SKIP_MARGIN;
        for (j, s) in self.ball_segments[lo..=hi].iter().enumerate() {
            if lo + j == first || s.beyond(p, reach) {
                continue;
            }
            let d2 = s.dist2(p);
            if d2 < best {
                best = d2;
                reach = best.sqrt() + SKIP_MARGIN;
            }
        }
        Some(best.sqrt() + CUTTER_BOUND_TOLERANCE)
    }

    /// The bound of the sample `step`/`step_cc` has just matched (state after
    /// the step).
    #[inline]
    pub fn cutter_bound(&self, st: &ActualState, cl: V3, u: V3) -> Option<f64> {
        self.cutter_bound_at(st.seg_l as usize, cl, u)
    }

    /// ε_C of sample `k` as the objective counts it: 0 where the reference
    /// does not cut, the bound (with the sign of ε_C) where |ε_C| exceeds it.
    #[inline]
    pub fn objective_eps(&self, k: usize, st: &ActualState, cl: V3, u: V3, eps_c: f64) -> f64 {
        if !self.is_cutting(k) {
            return 0.0;
        }
        // The bound is at least the tolerance (a distance plus it), so an
        // estimate within the tolerance is never clamped: no bound needed.
        if eps_c.abs() <= CUTTER_BOUND_TOLERANCE {
            return eps_c;
        }
        match self.cutter_bound(st, cl, u) {
            Some(b) if eps_c.abs() > b => b.copysign(eps_c),
            _ => eps_c,
        }
    }

    /// Per sample of a whole actual path (N, 6): the cutter bound (NaN for
    /// non-ball tools), from the same ε_L tracker as `evaluate`.
    pub fn cutter_bounds(&self, act_clu: &[f64]) -> Result<Vec<f64>> {
        let n = super::reference::check_rows("act_clu", act_clu)?;
        let mut st = self.initial_state(0);
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let (cl, u) = super::reference::read_pose("act_clu", act_clu, k)?;
            self.match_l(&mut st, cl);
            out.push(self.cutter_bound(&st, cl, u).unwrap_or(f64::NAN));
        }
        Ok(out)
    }
}
