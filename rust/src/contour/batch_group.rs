//! Σ ε_C² of a group of search candidates at once (the batch entry point's
//! kernel; `LANES` = 8 candidates per group).
//!
//! The candidates of one search decision are perturbations of one trajectory
//! (other gains over a short horizon): at a given sample they nearly always
//! sit on the same reference segments and take the same path through the
//! trackers. For such a sample the group is evaluated together, lane by lane
//! (`simd_lane::L`: on x86-64 two AVX registers, one instruction computing a value
//! for four candidates and the two halves' latencies overlapping; the segment
//! data is loaded once for the group, and the trackers' decisions are taken
//! once for it). Every value is computed by the same expressions as in
//! `step_cc`, and the common path is taken only where `step_cc` would take it
//! for each candidate, so the sums are bit for bit those of `sum_sq_one`. Any
//! other sample (lanes on different segments, a fresh state, a tracker that
//! moves further or is pulled to its second seed, a degenerate normal) is run
//! through `step_cc` candidate by candidate: the definition itself.

use super::simd_lane::{self as lane, L, P};
use super::{ActualState, ContourReference};
use crate::tool::{norm, scale};

/// Candidates per kernel call.
pub(super) const LANES: usize = lane::N;

/// The `ActualState`s of a group that share their sample index and ε_L segment (and are
/// not fresh), the foot parameters lane by lane: the states of a lockstep run.
/// (The ε_C segment and foot are outputs of a sample, never read by the next:
/// they are taken from the run's samples.)
#[derive(Clone, Copy)]
struct Group {
    k: usize,
    seg_l: u32,
    lam_l: L,
    seg_c: u32,
    lam_c: L,
}

impl Group {
    #[inline(always)]
    fn of(st: &[ActualState; LANES]) -> Option<Group> {
        let s0 = st[0];
        if st.iter().any(|s| s.fresh || s.seg_l != s0.seg_l || s.k != s0.k) {
            return None;
        }
        let lam = |f: fn(&ActualState) -> f64| L::from_array(std::array::from_fn(|l| f(&st[l])));
        Some(Group { k: s0.k, seg_l: s0.seg_l, lam_l: lam(|s| s.lam_l), seg_c: s0.seg_c, lam_c: lam(|s| s.lam_c) })
    }

    #[inline(always)]
    fn store(&self, st: &mut [ActualState; LANES]) {
        let (lam_l, lam_c) = (self.lam_l.to_array(), self.lam_c.to_array());
        for (l, s) in st.iter_mut().enumerate() {
            *s = ActualState {
                k: self.k,
                seg_l: self.seg_l,
                lam_l: lam_l[l],
                seg_c: self.seg_c,
                lam_c: lam_c[l],
                fresh: false,
            };
        }
    }
}

impl ContourReference {
    /// `sum_sq_one` of a group of candidates (each row-major (horizon, 6), equal
    /// lengths), bit for bit.
    pub(super) fn sum_sq_group(&self, start: &ActualState, cands: [&[f64]; LANES]) -> [f64; LANES] {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above)
                return unsafe { self.sum_sq_group_avx2(start, cands) };
            }
            // `simd_lane::L` is AVX here: without it, one by one
            cands.map(|c| self.sum_sq_one(start, c))
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.sum_sq_group_lanes(start, cands)
    }

    /// The kernel compiled for AVX2, where `simd_lane::L` may run. No FMA: the
    /// results stay those of the scalar code.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sum_sq_group_avx2(&self, start: &ActualState, cands: [&[f64]; LANES]) -> [f64; LANES] {
        self.sum_sq_group_lanes(start, cands)
    }

    #[inline(always)]
    fn sum_sq_group_lanes(&self, start: &ActualState, cands: [&[f64]; LANES]) -> [f64; LANES] {
        let h = cands[0].len() / 6;
        // the one check that keeps the row reads below in range
        assert!(cands.iter().all(|c| c.len() == 6 * h), "candidates of unequal length");
        // SAFETY: i < h and every candidate holds h rows of 6 (checked above)
        let row = |l: usize, i: usize| -> &[f64; 6] { unsafe { &*(cands[l].as_ptr().add(6 * i) as *const [f64; 6]) } };
        let mut st = [*start; LANES];
        let mut acc = [0.0; LANES];
        let lockstep = self.lockstep_applies();
        // Candidates that disagree tend to go on disagreeing, and a failed
        // try costs up to a lockstep sample on top of the scalar ones:
        // after two failures in a row the rest of the horizon goes candidate
        // by candidate (as `sum_sq_one`, from the states reached). Only the
        // speed depends on that: both ways give the same bits.
        let mut misses = 0;
        let mut i = 0;
        while i < h && lockstep && misses < 2 {
            if let Some(mut group) = Group::of(&st) {
                // a run of lockstep samples, the states and sums in registers
                // (each lane's sum gets the same additions in the same order)
                let mut sum = L::from_array(acc);
                while i < h {
                    let (cl, u) = lane::rows(std::array::from_fn(|l| row(l, i)));
                    // normalised exactly as `sum_sq_one` (and `read_pose`) does
                    let u = lane::scale_p(u, lane::splat(1.0) / lane::dot_pp(u, u).sqrt());
                    let Some(eps) = self.step_group(&mut group, &cl, &u) else {
                        break;
                    };
                    sum = sum + eps * eps;
                    misses = 0;
                    i += 1;
                }
                acc = sum.to_array();
                if group.k != st[0].k {
                    group.store(&mut st);
                }
                if i == h {
                    break;
                }
            }
            // sample i candidate by candidate
            misses += 1;
            for l in 0..LANES {
                let r = row(l, i);
                let u = [r[3], r[4], r[5]];
                let (e, _, _) = self.step_cc(&mut st[l], [r[0], r[1], r[2]], scale(u, 1.0 / norm(u)));
                acc[l] += e * e;
            }
            i += 1;
        }
        for l in 0..LANES {
            for r in cands[l][6 * i..].chunks_exact(6) {
                let u = [r[3], r[4], r[5]];
                let (e, _, _) = self.step_cc(&mut st[l], [r[0], r[1], r[2]], scale(u, 1.0 / norm(u)));
                acc[l] += e * e;
            }
        }
        acc.map(|a| if a.is_finite() { a } else { f64::INFINITY })
    }

    /// The common branch of `actual_cc` exists for θn = 0 only, and is
    /// written here for the ball (no v of (1.3)).
    fn lockstep_applies(&self) -> bool {
        self.pose.yaw_free() && !self.tool.needs_v()
    }

    /// One sample of a group in lockstep: `step_cc` of each candidate, returning
    /// their signed ε_C. `None` (state untouched) when they are not on
    /// the same ε_L segment, or disagree on a decision.
    #[inline(always)]
    fn step_group(&self, group: &mut Group, cl: &P, u: &P) -> Option<L> {
        // `match_l` (a fresh state's window scan is left to `step_cc`)
        let (lo, hi) = self.window(group.k);
        let ns = self.vertex_of_sample.len();
        let vk = self.vertex_of_sample[group.k.min(ns - 1)] as usize;
        let (j, (_, lam_l, _)) = self.cl_line.track_lanes(group.seg_l as usize, vk, lo, hi, cl)?;
        // `match_c`
        let cc = self.actual_cc_ball_lanes(j, lam_l, cl, u)?;
        let (jc, (d2, lam_c, e)) = self.cc_line.track_lanes(j, j, lo, hi, &cc)?;
        // `signed`: the sign of (1.21) with the normal interpolated at the foot
        let (na, nb) = (self.n[jc], self.n[jc + 1]);
        let nf = lane::axpy_p(lane::splat3(na), lam_c, lane::splat3(crate::tool::sub(nb, na)));
        let below = lane::dot_pp(nf, e).lt(lane::splat(0.0));
        let d = d2.sqrt();
        *group = Group { k: group.k + 1, seg_l: j as u32, lam_l, seg_c: jc as u32, lam_c };
        Some(d.select(below, -d))
    }

    /// `actual_cc` of the group's points on ε_L segment j where it takes its common
    /// branch (`feed_param`, then `cc_interpolated_feed` with a ball), by the
    /// same expressions lane by lane; `None` when any lane would not.
    #[inline(always)]
    fn actual_cc_ball_lanes(&self, j: usize, lam: L, cl: &P, u: &P) -> Option<P> {
        // `feed_param`
        let len = self.cl_line.seg_len(j);
        let m = self.opts.min_step;
        let lam = if len > 2.0 * m {
            ((lam * lane::splat(len) - lane::splat(m)) / lane::splat(len - 2.0 * m)).clamp(0.0, 1.0)
        } else {
            lane::splat(1.0).select(lam.lt(lane::splat(0.5)), lane::splat(0.0))
        };
        // `cc_interpolated_feed`
        let (fa, fb) = (self.f[j], self.f[j + 1]);
        let (pa, pb) = (lane::splat3(fa), lane::splat3(fb));
        let mid = lane::axpy_p(pa, lam, lane::splat3(crate::tool::sub(fb, fa)));
        let big = lane::select_p(lane::select_p(mid, lam.le(lane::splat(0.0)), pa), lam.ge_one(), pb);
        let q = lane::dot_pp(big, big);
        if !lane::all(q.gt(lane::splat(1e-200))) {
            return None;
        }
        let a = lane::axpy_p(*u, -lane::dot_pp(*u, big) / q, big);
        // `unit(·, 1e-12)`
        let l = lane::dot_pp(a, a).sqrt();
        if !lane::all(lane::and(l.gt(lane::splat(1e-12)), l.is_finite())) {
            return None;
        }
        let n = lane::scale_p(a, lane::splat(1.0) / l);
        // `Tool::cc_offset` of a ball: −r (n − u)
        let d = lane::scale_p(lane::sub_pp(n, *u), lane::splat(-self.tool.corner_radius()));
        Some(lane::add_pp(*cl, d))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ContourOptions, ContourReference, Estimator, Tool};
    use super::*;
    use crate::tool::{norm, scale};

    /// The wavy y–z profile of benchmarks/bench_contour.py (curvature up to
    /// ~0.08 mm⁻¹, 0.3 mm samples, tilt 5°) as (C_L, u) rows, and an actual path
    /// lagging it by 4.3 samples with ±2 µm of deterministic noise.
    fn wavy(n: usize, tool_r: f64) -> (Vec<f64>, Vec<f64>) {
        let t = 5f64.to_radians();
        let row = |s: f64| {
            let z = 3.0 * (s / 12.0).sin() + (s / 4.0).sin();
            let dz = 0.25 * (s / 12.0).cos() + 0.25 * (s / 4.0).cos();
            let l = (1.0 + dz * dz).sqrt();
            let f = [0.0, 1.0 / l, dz / l];
            let nr = [0.0, -f[2], f[1]];
            let u = [0.0, t.cos() * nr[1] + t.sin() * f[1], t.cos() * nr[2] + t.sin() * f[2]];
            [tool_r * (nr[0] - u[0]), s + tool_r * (nr[1] - u[1]), z + tool_r * (nr[2] - u[2]), u[0], u[1], u[2]]
        };
        let r: Vec<f64> = (0..n).flat_map(|k| row(0.3 * k as f64)).collect();
        let a: Vec<f64> = (0..n)
            .flat_map(|k| {
                let mut p = row(0.3 * (k as f64 - 4.3).max(0.0));
                let w = ((k * 7919) % 13) as f64 / 13.0 - 0.5;
                p[2] += 0.004 * w;
                p[0] += 0.002 * w * w;
                p
            })
            .collect();
        (r, a)
    }

    /// Candidates for samples k0..k0+h: the actual path with small z offsets
    /// (lanes in lockstep), every 5th with 50 µm jumps on some samples (lanes
    /// that disagree: samples one by one), and one zigzagging (the rest of the
    /// horizon one by one).
    fn candidates(a: &[f64], k0: usize, h: usize, m: usize) -> Vec<f64> {
        let mut c = Vec::with_capacity(m * h * 6);
        for i in 0..m {
            for (s, row) in a[6 * k0..6 * (k0 + h)].chunks_exact(6).enumerate() {
                let mut r = [row[0], row[1], row[2], row[3], row[4], row[5]];
                r[2] += if i % 2 == 0 { 1e-4 } else { -1e-4 } * i as f64;
                if i % 5 == 4 && s % 3 == 1 {
                    r[1] += 0.05;
                }
                // from sample 10 on, zigzag by ±30 µm along the path: the group
                // disagrees sample after sample and finishes one by one
                if i == 6 && s >= 10 {
                    r[1] += if s % 2 == 0 { 0.03 } else { -0.03 };
                }
                c.extend_from_slice(&r);
            }
        }
        c
    }

    fn check(reference: &ContourReference, a: &[f64], expect_lockstep: bool) {
        let full = reference.evaluate(a).unwrap();
        let h = 25;
        for k0 in [30, 211, 377] {
            let mut st = reference.initial_state(0);
            reference.advance(&mut st, &a[..6 * k0]).unwrap();
            // two groups and one candidate alone; one group and a short one
            // (padded with copies of its last candidate)
            for m in [2 * LANES + 1, LANES + 3] {
                let cands = candidates(a, k0, h, m);
                let mut out = vec![0.0; m];
                reference.sum_sq_batch(&st, &cands, h, &mut out).unwrap();
                for (i, c) in cands.chunks_exact(6 * h).enumerate() {
                    let one = reference.sum_sq_one(&st, c);
                    assert_eq!(out[i].to_bits(), one.to_bits(), "candidate {i} of {m} at {k0}: {} vs {one}", out[i]);
                }
            }
            let m = LANES + 3;
            let cands = candidates(a, k0, h, m);
            let mut out = vec![0.0; m];
            reference.sum_sq_batch(&st, &cands, h, &mut out).unwrap();
            // candidates on the reference samples themselves, 4.0 samples
            // behind: every point sits on a vertex, at distance 0 of both its
            // segments (the tie rule of `descend`), Fig 1.15's ε_C = 0
            let on: Vec<f64> = (0..LANES + 2).flat_map(|_| reference_rows(reference, k0 - 4, h)).collect();
            let mut out_on = vec![0.0; LANES + 2];
            reference.sum_sq_batch(&st, &on, h, &mut out_on).unwrap();
            for (i, c) in on.chunks_exact(6 * h).enumerate() {
                assert_eq!(
                    out_on[i].to_bits(),
                    reference.sum_sq_one(&st, c).to_bits(),
                    "on the reference, {i} at {k0}"
                );
            }
            // candidate 0 is the actual path itself: the metric's own sum
            let metric: f64 = full.eps_c[k0..k0 + h].iter().map(|e| e * e).sum();
            assert_eq!(out[0].to_bits(), metric.to_bits(), "at {k0}");
            if lanes_can_run() {
                step_by_step(reference, a, &st, k0, h, expect_lockstep);
            }
        }
    }

    /// One group of candidates with z offsets of both signs (over- and
    /// under-cut lanes side by side, up to ±10 µm) walked through the horizon
    /// sample by sample: every lockstep sample must give each lane the signed
    /// ε_C (1.21) and the state of `step_cc`; the others go through `step_cc`.
    fn step_by_step(
        reference: &ContourReference,
        a: &[f64],
        st: &ActualState,
        k0: usize,
        h: usize,
        expect_lockstep: bool,
    ) {
        let cands: Vec<f64> = (0..LANES)
            .flat_map(|l| {
                let dz = 0.02 * (((l * 5) % 7) as f64 / 6.0 - 0.5);
                a[6 * k0..6 * (k0 + h)].chunks_exact(6).flat_map(move |r| [r[0], r[1], r[2] + dz, r[3], r[4], r[5]])
            })
            .collect();
        let mut group = [*st; LANES];
        let (mut taken, mut mixed) = (0, 0);
        for i in 0..h {
            let rows: [&[f64; 6]; LANES] =
                std::array::from_fn(|l| cands[6 * (l * h + i)..6 * (l * h + i) + 6].try_into().unwrap());
            let (cl, u) = lane::rows(rows);
            // the row loads and the transposition give the rows' own values
            let (lc, lu) = (lane::lanes(&cl), lane::lanes(&u));
            for (l, r) in rows.iter().enumerate() {
                assert_eq!((lc[l], lu[l]), ([r[0], r[1], r[2]], [r[3], r[4], r[5]]), "row {l} of sample {i} at {k0}");
            }
            let u = lane::scale_p(u, lane::splat(1.0) / lane::dot_pp(u, u).sqrt());
            let mut scalar = group;
            let e: [f64; LANES] = std::array::from_fn(|l| {
                let r = rows[l];
                let uu = [r[3], r[4], r[5]];
                reference.step_cc(&mut scalar[l], [r[0], r[1], r[2]], scale(uu, 1.0 / norm(uu))).0
            });
            let lock = if reference.lockstep_applies() { Group::of(&group) } else { None };
            if let Some(mut g) = lock {
                if let Some(eps) = reference.step_group(&mut g, &cl, &u) {
                    g.store(&mut group);
                    let eps = eps.to_array();
                    for l in 0..LANES {
                        assert_eq!(
                            eps[l].to_bits(),
                            e[l].to_bits(),
                            "lane {l} of sample {i} at {k0}: {} vs {}",
                            eps[l],
                            e[l]
                        );
                        assert_eq!(group[l], scalar[l], "lane {l} state after sample {i} at {k0}");
                    }
                    taken += 1;
                    mixed += (eps.iter().any(|&x| x > 0.0) && eps.iter().any(|&x| x < 0.0)) as usize;
                    continue;
                }
            }
            group = scalar;
        }
        if expect_lockstep {
            assert!(taken >= h - 2, "lockstep on {taken} of {h} samples at {k0}");
            assert!(mixed > 0, "no sample with over- and under-cut lanes at {k0}");
        } else {
            assert_eq!(taken, 0, "lockstep taken at {k0}");
        }
    }

    /// Rows k..k+h of the reference (C_L, u) as the reference holds them.
    fn reference_rows(r: &ContourReference, k: usize, h: usize) -> Vec<f64> {
        (k..k + h)
            .flat_map(|i| {
                let v = r.vertex_of_sample()[i] as usize;
                let (p, u) = (r.cl_line.pts()[v], r.tool_axes()[v]);
                [p[0], p[1], p[2], u[0], u[1], u[2]]
            })
            .collect()
    }

    /// `simd_lane::L` is AVX on x86-64: the direct calls of the test need the CPU's AVX2.
    fn lanes_can_run() -> bool {
        #[cfg(target_arch = "x86_64")]
        return std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        true
    }

    #[test]
    fn batch_in_groups_equals_one_by_one_bit_for_bit() {
        // ball, both estimators: the lockstep path (Σ ε_C² of (1.18)–(1.21))
        let (r, a) = wavy(600, 5.0);
        for est in [Estimator::Exact, Estimator::Thesis] {
            let opts = ContourOptions { estimator: est, ..Default::default() };
            let reference = ContourReference::new(&r, Tool::ball(5.0).unwrap(), 5.0, 0.0, opts).unwrap();
            check(&reference, &a, true);
        }
        // yaw θn ≠ 0 (1.16) and a toric tool (1.2): no lockstep, one by one
        let reference =
            ContourReference::new(&r, Tool::ball(5.0).unwrap(), 5.0, 10.0, ContourOptions::default()).unwrap();
        check(&reference, &a, false);
        let (r, a) = wavy(600, 3.0);
        let opts = ContourOptions { estimator: Estimator::Thesis, ..Default::default() };
        let reference = ContourReference::new(&r, Tool::toric(5.0, 3.0).unwrap(), 5.0, 0.0, opts).unwrap();
        check(&reference, &a, false);
    }
}
