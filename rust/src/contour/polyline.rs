//! A reference polyline as the trackers read it, and the point-to-polyline
//! matching of (1.18)–(1.20): the clamped point-to-segment distance of the
//! locally closest segment (local descent, amortised O(1) per sample).
//!
//! The descent compares squared distances computed exactly as the first
//! implementation did (`seg_dist`), so its decisions — and the matches — are
//! bit for bit the same. What is new is that segments which provably cannot
//! win a comparison are not evaluated: before the descent looks at the next
//! `LOOK_AHEAD` (or `LOOK_BACK`) segments one by one, it tests a lower bound of
//! the distance of the point to all of them at once (`Polyline::ahead_bound`,
//! `Polyline::behind_bound`: the point is behind the group along a direction
//! the group does not turn back from), with a safety margin far above the
//! rounding errors of both sides. Away from the vertices next to the foot point
//! (the usual case: the compared distance is the contour error, the vertices
//! are a sample step apart) one bound replaces four or two segment tests.

use rayon::prelude::*;

use super::simd_lane::{self as lane, L, M, P};
use crate::tool::{axpy, dot, sub, V3};

/// Segments looked at beyond the current one when descending forward (ties and
/// zero-length or µm segments near stops) and backward.
const LOOK_AHEAD: usize = 4;
const LOOK_BACK: usize = 2;

/// One segment i (from vertex i to i+1) as the tracker reads it: 64 bytes,
/// one cache line.
#[derive(Debug, Clone, Copy, Default)]
#[repr(align(64))]
struct Seg {
    d: V3,
    /// 1/|d|², 0 for a zero-length segment.
    il2: f64,
    /// 1/|d| (0 for a segment shorter than 1e-12 mm: no bound); d·il is the
    /// unit direction t of the bounds.
    il: f64,
    /// |d| (mm), computed as `norm(v_{i+1} − v_i)`.
    len: f64,
    /// min(0, min over the vertices v_{i+1}..=v_{i+LOOK_AHEAD} of (v − v_i)·t):
    /// the look-ahead group, segments i..i+LOOK_AHEAD−1, lies beyond v_i + mu·t.
    mu: f64,
    /// max(0, max over the vertices v_{i+1−LOOK_BACK}..=v_i of (v − v_{i+1})·t):
    /// the look-back group, segments i+1−LOOK_BACK..=i, lies before v_{i+1} + nu·t.
    nu: f64,
}

impl Seg {
    /// Segment i of the polyline through `pts`.
    #[inline(always)]
    fn new(pts: &[V3], i: usize) -> Seg {
        let n = pts.len() - 1;
        let d = sub(pts[i + 1], pts[i]);
        let l2 = dot(d, d);
        let l = l2.sqrt(); // = norm(d)
        let il = if l > 1e-12 && l.is_finite() { 1.0 / l } else { 0.0 };
        // mu and nu fold their vertices in the same order (from 0) away from the
        // ends (fixed-size windows, no bounds checks) as near them
        let (mut mu, mut nu) = (0.0f64, 0.0f64);
        if i >= LOOK_BACK - 1 && i + LOOK_AHEAD <= n {
            let w: &[V3; LOOK_BACK + LOOK_AHEAD] = pts[i + 1 - LOOK_BACK..=i + LOOK_AHEAD].try_into().unwrap();
            let (p, q) = (w[LOOK_BACK - 1], w[LOOK_BACK]); // v_i, v_{i+1}
            for v in &w[LOOK_BACK..] {
                mu = mu.min(dot(sub(*v, p), d) * il);
            }
            for v in &w[..LOOK_BACK] {
                nu = nu.max(dot(sub(*v, q), d) * il);
            }
        } else {
            for v in &pts[i + 1..=(i + LOOK_AHEAD).min(n)] {
                mu = mu.min(dot(sub(*v, pts[i]), d) * il);
            }
            for v in &pts[(i + 1).saturating_sub(LOOK_BACK)..=i] {
                nu = nu.max(dot(sub(*v, pts[i + 1]), d) * il);
            }
        }
        Seg { d, il2: if l2 > 1e-24 { 1.0 / l2 } else { 0.0 }, il, len: l, mu, nu }
    }
}

#[derive(Debug, Clone, Default)]
pub(super) struct Polyline {
    pts: Vec<V3>,
    seg: Vec<Seg>,
    /// Absolute safety margin of the bounds per unit of `best + 1` (see `skip`).
    margin: f64,
}

/// A match: segment, squared distance, foot parameter λ ∈ [0, 1], p − foot.
#[derive(Debug, Clone, Copy)]
pub(super) struct Match {
    pub j: usize,
    pub d2: f64,
    pub lam: f64,
    pub e: V3,
}

impl Polyline {
    /// The polyline through `pts` (at least 2 points), which it keeps. The
    /// segments are independent of each other: built in parallel.
    pub(super) fn new(pts: Vec<V3>) -> Polyline {
        let n = pts.len() - 1;
        let mut seg = crate::memory::vec_with_capacity(n);
        (0..n).into_par_iter().with_min_len(4096).map(|i| Seg::new(&pts, i)).collect_into_vec(&mut seg);
        // f64::max ignores NaN and is exact: the same maximum in any order
        let max_len = seg.par_iter().with_min_len(4096).map(|g| g.len).reduce(|| 0.0, f64::max);
        // The rounding errors of a bound and of the distances it stands for are
        // a few ulps of the distances from the point to the vertices involved,
        // which are below √best + (LOOK_AHEAD + LOOK_BACK + 2)·max_len; √best <
        // best + 1. The margin takes 1e-12 of that, ~5000 times the errors.
        let margin = 1e-12 * (1.0 + ((LOOK_AHEAD + LOOK_BACK + 2) as f64) * max_len);
        Polyline { pts, seg, margin: if margin.is_finite() { margin } else { f64::INFINITY } }
    }

    /// The vertices.
    pub(super) fn pts(&self) -> &[V3] {
        &self.pts
    }

    /// |v_{j+1} − v_j| (mm), bit for bit `norm(sub(v_{j+1}, v_j))`.
    #[inline(always)]
    pub(super) fn seg_len(&self, j: usize) -> f64 {
        self.seg[j].len
    }

    // Unchecked reads for the trackers, whose indices are proven in range once
    // per call (`track`, `scan`: the window [lo, hi] lies inside the segments;
    // every index below is a segment of [lo, hi] or its end vertex). The bounds
    // checks they replace were ~15 % of a batch point's instructions.
    #[inline(always)]
    fn seg_at(&self, i: usize) -> &Seg {
        debug_assert!(i < self.seg.len());
        // SAFETY: i < seg.len() (see above)
        unsafe { self.seg.get_unchecked(i) }
    }
    #[inline(always)]
    fn pt(&self, i: usize) -> V3 {
        debug_assert!(i < self.pts.len());
        // SAFETY: i ≤ seg.len() = pts.len() − 1 (see above)
        unsafe { *self.pts.get_unchecked(i) }
    }

    #[inline(always)]
    fn seg_dist(&self, j: usize, p: V3) -> (f64, f64, V3) {
        let g = self.seg_at(j);
        let w = sub(p, self.pt(j));
        let lam = (dot(w, g.d) * g.il2).clamp(0.0, 1.0);
        let e = axpy(w, -lam, g.d);
        (dot(e, e), lam, e)
    }

    /// True when a lower bound `g` of the distance of p to some segments
    /// proves that none of them has a computed squared distance below `best`.
    #[inline(always)]
    fn skip(&self, g: f64, best: f64) -> bool {
        let lb = g - self.margin * (best + 1.0);
        lb > 0.0 && lb * lb > best * (1.0 + 1e-9)
    }

    /// Segments i..i+LOOK_AHEAD−1 cannot be closer to p than `best`: for any
    /// point q of them, |q − p| ≥ (q − p)·t ≥ (v_i − p)·t + mu.
    #[inline(always)]
    fn ahead_bound(&self, i: usize, p: V3, best: f64) -> bool {
        let s = self.seg_at(i);
        self.skip(dot(sub(self.pt(i), p), s.d) * s.il + s.mu, best)
    }

    /// Segments i+1−LOOK_BACK..=i cannot be closer to p than `best`: for any
    /// point q of them, |q − p| ≥ (p − q)·t ≥ (p − v_{i+1})·t − nu.
    #[inline(always)]
    fn behind_bound(&self, i: usize, p: V3, best: f64) -> bool {
        let s = self.seg_at(i);
        self.skip(dot(sub(p, self.pt(i + 1)), s.d) * s.il - s.nu, best)
    }

    /// Segment i alone cannot be closer to p than `best` (p is beyond its end).
    #[inline(always)]
    fn behind_bound_one(&self, i: usize, p: V3, best: f64) -> bool {
        let s = self.seg_at(i);
        self.skip(dot(sub(p, self.pt(i + 1)), s.d) * s.il, best)
    }

    /// Local descent from `j` inside [lo, hi]: forward while one of the next
    /// `LOOK_AHEAD` segments is closer (the next one also when as close: a
    /// point at a shared vertex moves on), else backward while one of the
    /// previous `LOOK_BACK` is strictly closer.
    #[inline(always)]
    fn descend(&self, j: usize, lo: usize, hi: usize, p: V3) -> (usize, (f64, f64, V3)) {
        let mut j = j.clamp(lo, hi);
        let mut best = self.seg_dist(j, p);
        let mut moved = false;
        'fwd: loop {
            for m in 1..=LOOK_AHEAD {
                if j + m > hi {
                    break;
                }
                // the segments j+m..j+LOOK_AHEAD at once (the group may reach
                // beyond them and beyond hi: a superset only makes it stricter)
                if m <= 2 && self.ahead_bound(j + m, p, best.0) {
                    break;
                }
                let a = self.seg_dist(j + m, p);
                if a.0 < best.0 || (m == 1 && a.0 <= best.0) {
                    j += m;
                    best = a;
                    moved = true;
                    continue 'fwd;
                }
            }
            break;
        }
        if !moved {
            'back: loop {
                for m in 1..=LOOK_BACK {
                    if j < lo + m {
                        break;
                    }
                    // j−1 and j−2 at once, then j−2 alone
                    if m == 1 && self.behind_bound(j - 1, p, best.0) {
                        break;
                    }
                    if m == 2 && self.behind_bound_one(j - 2, p, best.0) {
                        break;
                    }
                    let a = self.seg_dist(j - m, p);
                    if a.0 < best.0 {
                        j -= m;
                        best = a;
                        continue 'back;
                    }
                }
                break;
            }
        }
        (j, best)
    }

    /// Closest segment inside [lo, hi] by local descent from `j0`; when the
    /// segment `j1` (a second seed, e.g. the one of the sample index) is closer
    /// than that result, the descent restarts from it, so that a tracker left
    /// behind (or ahead) on a local minimum is pulled back.
    #[inline(always)]
    pub(super) fn track(&self, j0: usize, j1: usize, lo: usize, hi: usize, p: V3) -> Match {
        // the one check that keeps every read of the descent in range
        assert!(lo <= hi && hi < self.seg.len(), "track window [{lo}, {hi}] outside the {} segments", self.seg.len());
        let (mut j, mut best) = self.descend(j0, lo, hi, p);
        let j1 = j1.clamp(lo, hi);
        if j1 != j {
            let b = self.seg_dist(j1, p);
            if b.0 < best.0 {
                let (jb, bb) = self.descend(j1, lo, hi, p);
                if bb.0 < best.0 {
                    (j, best) = (jb, bb);
                }
            }
        }
        Match { j, d2: best.0, lam: best.1, e: best.2 }
    }

    // ---- a group of points in lockstep (the batch kernel, `batch_group`) ----
    //
    // `seg_dist_lanes` … `behind_bound_one_lanes` are the scalar functions above lane by
    // lane, the same expressions over `lane::P` (structure of arrays, the
    // segment data broadcast); `descend_lanes`/`track_lanes` are `descend`/`track` with
    // each decision taken for the group at once.

    #[inline(always)]
    fn seg_dist_lanes(&self, j: usize, p: &P) -> (L, L, P) {
        let g = self.seg_at(j);
        let w = lane::sub_pp(*p, lane::splat3(self.pt(j)));
        let d = lane::splat3(g.d);
        let lam = (lane::dot_pp(w, d) * lane::splat(g.il2)).clamp(0.0, 1.0);
        let e = lane::axpy_p(w, -lam, d);
        (lane::dot_pp(e, e), lam, e)
    }

    #[inline(always)]
    fn skip_lanes(&self, g: L, best: L) -> M {
        let lb = g - lane::splat(self.margin) * (best + lane::splat(1.0));
        lane::and(lb.gt(lane::splat(0.0)), (lb * lb).gt(best * lane::splat(1.0 + 1e-9)))
    }

    #[inline(always)]
    fn ahead_bound_lanes(&self, i: usize, p: &P, best: L) -> M {
        let s = self.seg_at(i);
        let g = lane::dot_pp(lane::sub_pp(lane::splat3(self.pt(i)), *p), lane::splat3(s.d)) * lane::splat(s.il)
            + lane::splat(s.mu);
        self.skip_lanes(g, best)
    }

    #[inline(always)]
    fn behind_bound_lanes(&self, i: usize, p: &P, best: L) -> M {
        let s = self.seg_at(i);
        let g = lane::dot_pp(lane::sub_pp(*p, lane::splat3(self.pt(i + 1))), lane::splat3(s.d)) * lane::splat(s.il)
            - lane::splat(s.nu);
        self.skip_lanes(g, best)
    }

    #[inline(always)]
    fn behind_bound_one_lanes(&self, i: usize, p: &P, best: L) -> M {
        let s = self.seg_at(i);
        let g = lane::dot_pp(lane::sub_pp(*p, lane::splat3(self.pt(i + 1))), lane::splat3(s.d)) * lane::splat(s.il);
        self.skip_lanes(g, best)
    }

    /// `descend` of a group of points in lockstep: the same loop, each decision
    /// taken for the group at once; `None` as soon as they disagree on one (the
    /// caller then runs `descend` per point). Else every value and decision is
    /// `descend`'s for each point: the result is bit for bit `descend`'s.
    #[inline(always)]
    fn descend_lanes(&self, j: usize, lo: usize, hi: usize, p: &P) -> Option<(usize, (L, L, P))> {
        let mut j = j.clamp(lo, hi);
        let mut best = self.seg_dist_lanes(j, p);
        let mut moved = false;
        'fwd: loop {
            for m in 1..=LOOK_AHEAD {
                if j + m > hi {
                    break;
                }
                if m <= 2 && lane::uniform(self.ahead_bound_lanes(j + m, p, best.0))? {
                    break;
                }
                let a = self.seg_dist_lanes(j + m, p);
                let closer = if m == 1 { a.0.le(best.0) } else { a.0.lt(best.0) };
                if lane::uniform(closer)? {
                    j += m;
                    best = a;
                    moved = true;
                    continue 'fwd;
                }
            }
            break;
        }
        if !moved {
            'back: loop {
                for m in 1..=LOOK_BACK {
                    if j < lo + m {
                        break;
                    }
                    if m == 1 && lane::uniform(self.behind_bound_lanes(j - 1, p, best.0))? {
                        break;
                    }
                    if m == 2 && lane::uniform(self.behind_bound_one_lanes(j - 2, p, best.0))? {
                        break;
                    }
                    let a = self.seg_dist_lanes(j - m, p);
                    if lane::uniform(a.0.lt(best.0))? {
                        j -= m;
                        best = a;
                        continue 'back;
                    }
                }
                break;
            }
        }
        Some((j, best))
    }

    /// `track(j0, j1, lo, hi, ·)` of a group of points in lockstep (see
    /// `descend_lanes`): the common segment and, per point, (d², λ, p − foot), or
    /// `None` when they disagree on a decision.
    #[inline(always)]
    pub(super) fn track_lanes(&self, j0: usize, j1: usize, lo: usize, hi: usize, p: &P) -> Option<(usize, (L, L, P))> {
        assert!(lo <= hi && hi < self.seg.len(), "track window [{lo}, {hi}] outside the {} segments", self.seg.len());
        let (mut j, mut best) = self.descend_lanes(j0, lo, hi, p)?;
        let j1 = j1.clamp(lo, hi);
        if j1 != j && lane::uniform(self.seg_dist_lanes(j1, p).0.lt(best.0))? {
            let (jb, bb) = self.descend_lanes(j1, lo, hi, p)?;
            if lane::uniform(bb.0.lt(best.0))? {
                (j, best) = (jb, bb);
            }
        }
        Some((j, best))
    }

    /// The match of p on segment j, as the trackers return it when they end on j.
    #[inline(always)]
    pub(super) fn match_on(&self, j: usize, p: V3) -> Match {
        assert!(j < self.seg.len(), "segment {j} of {}", self.seg.len());
        let (d2, lam, e) = self.seg_dist(j, p);
        Match { j, d2, lam, e }
    }

    /// Closest segment of the whole window [lo, hi] (first of equals, starting
    /// with `j0`): the first match of a fresh state.
    pub(super) fn scan(&self, j0: usize, lo: usize, hi: usize, p: V3) -> Match {
        assert!(lo <= hi && hi < self.seg.len(), "scan window [{lo}, {hi}] outside the {} segments", self.seg.len());
        let mut j = j0.clamp(lo, hi);
        let mut best = self.seg_dist(j, p);
        for i in lo..=hi {
            let a = self.seg_dist(i, p);
            if a.0 < best.0 {
                j = i;
                best = a;
            }
        }
        Match { j, d2: best.0, lam: best.1, e: best.2 }
    }
}
