//! Steps 2 and 3 of the plan (module docs of `feedrate`): a section's
//! s-grid with the geometric derivatives at the sampling scale and the
//! pointwise speed bound (1.27) with its tangential acceleration budget; and
//! the time-optimal V/A-only profile that bounds the cycle time from below.

use crate::errors::{OgaError, Result};
use crate::machine::Machine;

use super::geometry::Path;
use super::jerk_lp;
use super::verify::limits;
use super::{AxisUse, ALPHA, BETA};

/// Everything on a section's s-grid that does not depend on the FIR length.
/// Grid point i is at s0 + i·h (absolute arc length).
pub(super) struct Grid {
    pub(super) n: usize,
    pub(super) h: f64,
    pub(super) s0: f64,
    pub(super) length: f64,
    /// (A, C) before the section's first point (IKT chaining).
    pub(super) prev: (f64, f64),
    /// max over ±Δ of |q_s|, |q_ss|, |q_sss| per axis.
    pub(super) qs: Vec<[f64; 5]>,
    pub(super) qss: Vec<[f64; 5]>,
    pub(super) qsss: Vec<[f64; 5]>,
    /// (1.27) cap with margins, mm/s.
    pub(super) cap: Vec<f64>,
    /// F at grid points (min of adjacent segments at a vertex), mm/s.
    pub(super) feed: Vec<f64>,
    pub(super) fmax: f64,
    /// Signed raw stencil values (for the lower bound).
    pub(super) rs: Vec<[f64; 5]>,
    pub(super) rss: Vec<[f64; 5]>,
    /// Pose at the last grid point.
    pub(super) last: [f64; 5],
    /// Arc lengths (section-local) of the vertices where the path may kink.
    pub(super) kinks: Vec<f64>,
}

/// Erosion with a radius per source point: out[i] = min over j with
/// |i − j| ≤ radius[j] of values[j] (and ≤ values[i]). Painting in increasing
/// value order with a "next unpainted cell" forest: O(n log n).
pub(super) fn erode_variable(values: &[f64], radius: &[usize]) -> Vec<f64> {
    let n = values.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut out = vec![f64::NAN; n];
    let mut next: Vec<usize> = (0..=n).collect();
    fn find(next: &mut [usize], mut i: usize) -> usize {
        while next[i] != i {
            next[i] = next[next[i]];
            i = next[i];
        }
        i
    }
    for &j in &order {
        let lo = j.saturating_sub(radius[j]);
        let hi = (j + radius[j]).min(n - 1);
        let mut i = find(&mut next, lo);
        while i <= hi {
            out[i] = values[j];
            next[i] = i + 1;
            i = find(&mut next, i + 1);
        }
    }
    out
}

pub(super) fn sliding(values: &[f64], r: usize, take_max: bool) -> Vec<f64> {
    // Monotone deque: O(n) sliding max/min over [i−r, i+r].
    let n = values.len();
    let mut out = vec![0.0; n];
    let mut dq: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    let better = |a: f64, b: f64| if take_max { a >= b } else { a <= b };
    let mut next = 0;
    for (i, o) in out.iter_mut().enumerate() {
        let hi = (i + r).min(n - 1);
        while next <= hi {
            while let Some(&b) = dq.back() {
                if better(values[next], values[b]) {
                    dq.pop_back();
                } else {
                    break;
                }
            }
            dq.push_back(next);
            next += 1;
        }
        while let Some(&f) = dq.front() {
            if f + r < i {
                dq.pop_front();
            } else {
                break;
            }
        }
        *o = values[*dq.front().unwrap()];
    }
    out
}

impl Grid {
    pub(super) fn new(
        machine: &Machine,
        path: &Path,
        s0: f64,
        s1: f64,
        prev: (f64, f64),
        te: f64,
        margin: f64,
    ) -> Result<Grid> {
        let length = s1 - s0;
        // The section's own top feed (a rapid elsewhere does not coarsen a
        // slow cut's grid nor widen its erosion).
        let fmax = path.max_feed_between(s0, s1);
        let mut h = (fmax * te / 4.0).max(path.length() / 4.0e6);
        let n = ((length / h).ceil() as usize + 1).max(33);
        h = length / (n - 1) as f64;
        let s: Vec<f64> = (0..n).map(|i| if i + 1 == n { s1 } else { s0 + h * i as f64 }).collect();
        let q = path.joints(machine, &s, prev)?;
        // Pad by linear extrapolation (tangent of the end cells) for the stencils:
        // each section starts and ends at rest, the neighbours do not matter.
        const P: usize = 8;
        let mut qp = Vec::with_capacity(n + 2 * P);
        for j in (1..=P).rev() {
            qp.push(std::array::from_fn::<f64, 5, _>(|a| q[0][a] - j as f64 * (q[1][a] - q[0][a])));
        }
        qp.extend_from_slice(&q);
        for j in 1..=P {
            qp.push(std::array::from_fn::<f64, 5, _>(|a| q[n - 1][a] + j as f64 * (q[n - 1][a] - q[n - 2][a])));
        }
        let d = 4.0 * h;
        let (mut rs, mut rss) = (vec![[0.0; 5]; n], vec![[0.0; 5]; n]);
        let (mut aqs, mut aqss, mut aqsss) = (vec![[0.0; 5]; n], vec![[0.0; 5]; n], vec![[0.0; 5]; n]);
        for i in 0..n {
            let c = i + P;
            for a in 0..5 {
                let v1 = (qp[c + 2][a] - qp[c - 2][a]) / d;
                let v2 = (qp[c + 4][a] - 2.0 * qp[c][a] + qp[c - 4][a]) / (d * d);
                let v3 = (qp[c + 6][a] - 3.0 * qp[c + 2][a] + 3.0 * qp[c - 2][a] - qp[c - 6][a]) / (d * d * d);
                rs[i][a] = v1;
                rss[i][a] = v2;
                aqs[i][a] = v1.abs();
                aqss[i][a] = v2.abs();
                aqsss[i][a] = v3.abs();
            }
        }
        let widen = |x: &Vec<[f64; 5]>| -> Vec<[f64; 5]> {
            let mut out = vec![[0.0; 5]; n];
            for a in 0..5 {
                let col: Vec<f64> = x.iter().map(|r| r[a]).collect();
                let w = sliding(&col, 4, true);
                for i in 0..n {
                    out[i][a] = w[i];
                }
            }
            out
        };
        let (qs, qss, qsss) = (widen(&aqs), widen(&aqss), widen(&aqsss));
        // F at a grid point: the least feed of the blocks within ±2h of it,
        // inside the section only (its ends are at rest: the block beyond a
        // stop does not slow the section down, nor, through the FIR erosion,
        // its neighbourhood).
        let mut feed = vec![0.0; n];
        let mut seg = path.seek(0, s0);
        for i in 0..n {
            let (lo, hi) = ((s[i] - 2.0 * h).max(s0), (s[i] + 2.0 * h).min(s1));
            seg = path.seek(seg, lo);
            while seg + 1 < path.n_seg() && path.cum[seg + 1] <= lo {
                seg += 1;
            }
            let mut f = path.feed[seg];
            let mut k = seg + 1;
            while k < path.n_seg() && path.cum[k] < hi {
                f = f.min(path.feed[k]);
                k += 1;
            }
            feed[i] = f;
        }
        let lim = limits(machine);
        let cap: Vec<f64> = (0..n)
            .map(|i| {
                let mut c = feed[i];
                for a in 0..5 {
                    let l = &lim[a];
                    if qs[i][a] > 0.0 {
                        c = c.min(margin * l.v / qs[i][a]);
                    }
                    if qss[i][a] > 0.0 {
                        c = c.min((ALPHA * margin * l.a / qss[i][a]).sqrt());
                    }
                    if qsss[i][a] > 0.0 {
                        c = c.min((BETA * margin * l.j / qsss[i][a]).cbrt());
                    }
                }
                c
            })
            .collect();
        if let Some(i) = cap.iter().position(|&c| c < 1e-6) {
            let seg = path.seek(0, s[i]);
            return Err(OgaError::Unreachable {
                sample: path.row[seg + 1],
                message: format!(
                    "the joint path is (nearly) discontinuous at s = {:.6} mm (a rotary axis would need more than V^max at 1e-6 mm/s; e.g. a pass through the A = 0 singularity changing C)",
                    s[i]
                ),
            });
        }
        let last = q[n - 1];
        let kinks: Vec<f64> = (1..path.cl.len() - 1)
            .filter(|&v| path.is_break(v) && path.cum[v] > s0 - h && path.cum[v] < s1 + h)
            .map(|v| path.cum[v] - s0)
            .collect();
        Ok(Grid { n, h, s0, length, prev, qs, qss, qsss, cap, feed, fmax, rs, rss, last, kinks })
    }

    /// Tangential acceleration bound a_t(s) for a FIR of length `tf`.
    /// `space`: the arc-length window L (mm) of the b = ṡ² moving average, when
    /// the plan smooths in s (the time FIR of `tf` then only rounds the ends).
    /// `ends`: grid cells from either end where the time FIR still rounds the
    /// start/stop jump of s̈ (space mode only).
    pub(super) fn tangential(
        &self,
        lim: &[AxisUse; 5],
        margin: f64,
        tf: f64,
        space: Option<f64>,
        ends: usize,
    ) -> Vec<f64> {
        (0..self.n)
            .map(|i| {
                let near_end = i <= ends || i + ends >= self.n;
                let c = self.cap[i];
                let mut at = f64::INFINITY;
                for (a, l) in lim.iter().enumerate() {
                    let (qs, qss, qsss) = (self.qs[i][a], self.qss[i][a], self.qsss[i][a]);
                    let rem_a = margin * l.a - qss * c * c;
                    if qs > 0.0 {
                        at = at.min(rem_a / qs);
                    }
                    let rem_j = margin * l.j - qsss * c * c * c;
                    let den = match space {
                        // s⃛ = ṡ b̃''/2 with |b̃''| ≤ 4 a_t / L inside, a_t/T_f at the ends.
                        Some(l) => {
                            qs * if near_end { (2.0 * c / l).max(1.0 / tf) } else { 2.0 * c / l } + 3.0 * qss * c
                        }
                        None => 2.0 * qs / tf + 3.0 * qss * c,
                    };
                    if den > 0.0 {
                        at = at.min(rem_j / den);
                    }
                }
                at.clamp(1e-9, 1e12)
            })
            .collect()
    }
}

/// Time-optimal V/A-only profile b = ṡ² of a grid under `scale`·(V, A)
/// (bidirectional integration of −A ≤ q_s s̈ + q_ss ṡ² ≤ A, ṡ ≤ min(F, V/|q_s|),
/// Bobrow 1985), (mm/s)². Any profile meeting those limits lies below it.
pub(super) fn va_bound(grid: &Grid, lim: &[AxisUse; 5], scale: f64) -> Vec<f64> {
    let (rs, rss) = (&grid.rs, &grid.rss);
    let n = grid.n;
    let h = grid.h;
    let cap2: Vec<f64> = (0..n)
        .map(|i| {
            let mut c = grid.feed[i] * grid.feed[i];
            for a in 0..5 {
                if rs[i][a] != 0.0 {
                    c = c.min((scale * lim[a].v / rs[i][a]).powi(2));
                }
                if rss[i][a] != 0.0 {
                    c = c.min(scale * lim[a].a / rss[i][a].abs());
                }
            }
            c
        })
        .collect();
    // Admissible s̈ interval at (i, b) from −A ≤ q_s s̈ + q_ss b ≤ A.
    let range = |i: usize, b: f64| -> (f64, f64) {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for a in 0..5 {
            let (qs, qss, al) = (rs[i][a], rss[i][a], scale * lim[a].a);
            if qs.abs() < 1e-12 {
                continue;
            }
            let (x, y) = ((-al - qss * b) / qs, (al - qss * b) / qs);
            lo = lo.max(x.min(y));
            hi = hi.min(x.max(y));
        }
        (lo.min(0.0), hi.max(0.0))
    };
    let mut b = cap2;
    b[0] = 0.0;
    b[n - 1] = 0.0;
    for i in 0..n - 1 {
        let (_, hi) = range(i, b[i]);
        b[i + 1] = b[i + 1].min(b[i] + 2.0 * h * hi);
    }
    for i in (0..n - 1).rev() {
        let (lo, _) = range(i + 1, b[i + 1]);
        b[i] = b[i].min(b[i + 1] - 2.0 * h * lo);
    }
    b
}

/// Time-optimal V/A-only traversal time of a grid (lower bound), s.
pub(super) fn lower_bound(grid: &Grid, lim: &[AxisUse; 5]) -> f64 {
    jerk_lp::traversal_time(&va_bound(grid, lim, 1.0), grid.h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sliding_min_max() {
        let v = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        assert_eq!(sliding(&v, 1, true), vec![3.0, 4.0, 4.0, 5.0, 9.0, 9.0, 9.0, 6.0]);
        assert_eq!(sliding(&v, 1, false), vec![1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
    }
}
