//! Step 4 of the plan (module docs of `feedrate`): the jerk-limited profile
//! by V/A look-ahead and a FIR (in time, or a moving average of ṡ² in arc
//! length followed by a short time FIR), with its verification/repair loop.

use crate::errors::{OgaError, Result};
use crate::machine::Machine;

use super::bounds::{erode_variable, sliding, Grid};
use super::geometry::Path;
use super::verify::{limits, verify};
use super::{PlanOptions, MAX_SAMPLES};

/// Forward/backward pass in b = ṡ² on the grid; returns ṡ at the grid points.
fn va_profile(cap: &[f64], at: &[f64], h: f64) -> Vec<f64> {
    let n = cap.len();
    let mut b: Vec<f64> = cap.iter().map(|c| c * c).collect();
    b[0] = 0.0;
    b[n - 1] = 0.0;
    for i in 0..n - 1 {
        let acc = at[i].min(at[i + 1]);
        b[i + 1] = b[i + 1].min(b[i] + 2.0 * h * acc);
    }
    for i in (0..n - 1).rev() {
        let acc = at[i].min(at[i + 1]);
        b[i] = b[i].min(b[i + 1] + 2.0 * h * acc);
    }
    b.into_iter().map(f64::sqrt).collect()
}

/// Moving average of b = ṡ² over ±w grid cells (arc-length window), with the
/// odd extension of b about both ends (keeps b = 0 there and a linear start
/// exact); returns ṡ.
fn smooth_b(v: &[f64], w: usize) -> Vec<f64> {
    let n = v.len();
    let b: Vec<f64> = v.iter().map(|x| x * x).collect();
    let ext = |i: isize| -> f64 {
        let last = (n - 1) as isize;
        if i < 0 {
            -b[((-i).min(last)) as usize]
        } else if i > last {
            -b[((2 * last - i).max(0)) as usize]
        } else {
            b[i as usize]
        }
    };
    let wi = w as isize;
    let mut prefix = Vec::with_capacity(n + 2 * w + 1);
    prefix.push(0.0);
    for i in -wi..(n as isize + wi) {
        let p = *prefix.last().unwrap();
        prefix.push(p + ext(i));
    }
    let inv = 1.0 / (2 * w + 1) as f64;
    (0..n)
        .map(|i| {
            // window [i−w, i+w] → prefix indices (i−w+w) .. (i+w+w+1)
            let sum = prefix[i + 2 * w + 1] - prefix[i];
            let bb = (sum * inv).max(0.0);
            if i == 0 || i == n - 1 {
                0.0
            } else {
                bb.sqrt()
            }
        })
        .collect()
}

/// Samples the piecewise-constant-acceleration profile ṡ(s) at T_e: s₁(kT_e)
/// (local arc length), ending with one sample at exactly `length`.
/// Stops (returning more than `max_samples` samples) when the profile would
/// need more, e.g. at a zero interior speed.
pub(super) fn sample_profile(v: &[f64], h: f64, length: f64, te: f64, max_samples: usize) -> Vec<f64> {
    let n = v.len();
    let mut out = vec![0.0];
    let mut t0 = 0.0;
    let mut k = 1usize;
    for i in 0..n - 1 {
        let (v0, v1) = (v[i], v[i + 1]);
        let dt = 2.0 * h / (v0 + v1);
        let ac = (v1 * v1 - v0 * v0) / (2.0 * h);
        let s0 = h * i as f64;
        let s1 = if i + 2 == n { length } else { h * (i + 1) as f64 };
        while (k as f64) * te < t0 + dt {
            let tau = k as f64 * te - t0;
            out.push((s0 + v0 * tau + 0.5 * ac * tau * tau).clamp(s0, s1));
            k += 1;
            if out.len() > max_samples {
                return out;
            }
        }
        t0 += dt;
    }
    out.push(length);
    out
}

/// Moving average of m samples with rest padding (s₁[0] before, the last after).
pub(super) fn fir(s1: &[f64], m: usize) -> Vec<f64> {
    let n = s1.len();
    let last = s1[n - 1];
    let inv = 1.0 / m as f64;
    (0..n + m - 1)
        .map(|k| {
            let mut acc = 0.0;
            for i in 0..m {
                let idx = k as isize - i as isize;
                acc += if idx < 0 {
                    s1[0]
                } else if idx as usize >= n {
                    last
                } else {
                    s1[idx as usize]
                };
            }
            acc * inv
        })
        .collect()
}

/// Jerk limitation of a candidate plan.
#[derive(Debug, Clone, Copy)]
pub(super) enum Filter {
    /// Time FIR of T_f on s(t).
    Time(f64),
    /// Moving average of b = ṡ² over an arc-length window L (mm), then a
    /// time FIR of T_f (which rounds the start and the stop).
    Space(f64, f64),
}

pub(super) struct Candidate {
    /// Absolute arc lengths of the section's samples (first = s0, last = s0 + length).
    pub(super) s: Vec<f64>,
    pub(super) q: Vec<[f64; 5]>,
    pub(super) tf: f64,
    pub(super) iterations: usize,
    /// Planned by the jerk-limited LP (else by a FIR candidate).
    pub(super) lp: bool,
}

/// Plans one section (rest to rest) with a FIR of about `tf_wanted` s; the
/// verification/repair loop of step 5.
pub(super) fn plan_section(
    machine: &Machine,
    path: &Path,
    grid: &Grid,
    opts: &PlanOptions,
    filter: Filter,
    max_samples: usize,
) -> Result<Candidate> {
    let te = opts.te;
    let (tf_wanted, space) = match filter {
        Filter::Time(tf) => (tf, None),
        Filter::Space(l, tf) => (tf, Some(l)),
    };
    let m = ((tf_wanted / te).round() as usize).max(1);
    let tf = m as f64 * te;
    let lim = limits(machine);
    let h = grid.h;
    // Half window of the b moving average, grid cells.
    let w = space.map_or(0, |l| ((l / (2.0 * h)).round() as usize).max(1));
    if w > 0 && 4 * w + 2 > grid.n {
        // The b average needs the section to hold two windows.
        return Err(OgaError::input(
            "toolpath",
            format!("section of {:.3} mm too short for an arc-length window", grid.length),
        ));
    }
    let space = space.map(|_| 2.0 * w as f64 * h);
    // Distance the FIR window (plus the (2.30) stencil) can span.
    let reach = ((grid.fmax * (tf + 3.0 * te)) / h).ceil() as usize + 4 + w;
    let at_base = grid.tangential(&lim, opts.margin, tf, space, 2 * reach);
    let mut mult_v = vec![1.0f64; grid.n];
    let mut mult_a = vec![1.0f64; grid.n];
    let mut last_msg = String::new();
    for iteration in 1..=opts.max_iterations {
        let cap: Vec<f64> = grid.cap.iter().zip(&mult_v).map(|(c, m)| c * m).collect();
        let at: Vec<f64> = at_base.iter().zip(&mult_a).map(|(a, m)| a * m).collect();
        // Erosion: the FIR mixes positions over the distance covered in
        // T_f + 3T_e at the local speed (≤ cap + a·(T_f + 3T_e), the V/A profile
        // being acceleration-bounded), the b average over ±w cells.
        let tw = tf + 3.0 * te;
        let amax = at.iter().cloned().fold(0.0, f64::max);
        let mut radius: Vec<usize> = cap
            .iter()
            .map(|&c| ((c.min(grid.fmax) + amax * tw).min(grid.fmax) * tw / h).ceil() as usize + 4 + w)
            .collect();
        // Near a kink (corner or linear block of the spline) the speed bound
        // does not hold over the window: full F_max reach there.
        for &sk in &grid.kinks {
            let c = (sk / h).round() as isize;
            let lo = (c - reach as isize).max(0) as usize;
            let hi = ((c + reach as isize).max(0) as usize).min(grid.n - 1);
            for r in &mut radius[lo.min(hi)..=hi] {
                *r = (*r).max(reach);
            }
        }
        let (cap_e, at_e) = if path.spline.is_some() {
            (erode_variable(&cap, &radius), erode_variable(&at, &radius))
        } else {
            // G1 polyline: every vertex is a dip, the local-speed argument is
            // too optimistic there; erode over the full F_max reach.
            (sliding(&cap, reach, false), sliding(&at, reach, false))
        };
        let mut v = va_profile(&cap_e, &at_e, h);
        if w > 0 {
            v = smooth_b(&v, w);
        }
        let s1 = sample_profile(&v, h, grid.length, te, max_samples.min(MAX_SAMPLES));
        if s1.len() > max_samples.min(MAX_SAMPLES) {
            return Err(OgaError::input(
                "toolpath",
                format!(
                    "feedrate planning needs more than {} samples for {:.3} mm from s = {:.3} mm: {last_msg}",
                    max_samples.min(MAX_SAMPLES),
                    grid.length,
                    grid.s0
                ),
            ));
        }
        let sl = fir(&s1, m);
        let s: Vec<f64> = sl.iter().map(|x| grid.s0 + x).collect();
        let q = path.joints(machine, &s, grid.prev)?;
        // Verification by (2.30) against the full limits.
        let found = verify(grid, &lim, &machine.kinematics.kind.axis_names(), te, &sl, &s, &q, reach);
        if found.worst.0 <= 1.0 {
            return Ok(Candidate { s, q, tf, iterations: iteration, lp: false });
        }
        let factor = found.speed_factor();
        last_msg = found.worst.1;
        for i in 0..grid.n {
            if factor[i] < 1.0 {
                mult_v[i] *= factor[i];
                mult_a[i] *= factor[i] * factor[i];
            }
        }
    }
    Err(OgaError::input(
        "toolpath",
        format!(
            "feedrate planning did not meet the axis limits after {} rounds (T_f = {tf} s): {last_msg}",
            opts.max_iterations
        ),
    ))
}
