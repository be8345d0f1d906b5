//! Smooth geometric interpolation of G1 blocks: a C² cubic spline through the
//! block points, the way CNC "smoothing"/"spline compressor" functions machine
//! CAM polylines (Siemens COMPCAD, Heidenhain cycle 32, Fanuc AI nano smoothing).
//!
//! # Why
//! A CAM post-processor approximates the part's C_L curve by chords within a
//! chordal tolerance (App. B: 1e-4 mm). Interpolating those chords linearly
//! (§1.2.4) puts a kink at every block; sampled at T_e, a kink of sagitta δ shows
//! a (2.30) jerk of about 8δ/T_e³ (3700 mm/s³ at 6 ms for δ = 1e-4 mm, 216× that
//! at 1 ms) that no feedrate can remove except by crawling. The spline restores
//! the smooth curve the CAM system sampled: it passes through every block point
//! and deviates from the chords by about the sagitta, i.e. the CAM tolerance.
//!
//! # Construction
//! * Parameter: cumulative chord length of C_L (the standard choice for
//!   G1 data; it is within O(κ²h²) of arc length). The arc length (1.11) along
//!   the spline itself is computed by 5-point Gauss–Legendre quadrature of
//!   |dC_L/dt| and inverted by Newton's method, so s is the true arc length of
//!   the interpolated C_L curve.
//! * Components: the three C_L coordinates and the three tool-axis components
//!   u = (i, j, k) are splined with the same knots (natural end conditions,
//!   one tridiagonal solve per run); u is renormalised on evaluation. The joint
//!   path q(s) follows by the IKT, C² wherever the IKT is smooth.
//! * Runs and breaks: the spline is cut at *corners* (C_L turning angle above
//!   `corner_deg`, or tool-axis turning above it between consecutive blocks), so
//!   that a real G1 corner stays a corner (and becomes an exact stop in the
//!   planner). Every segment whose spline leaves its chord by more than
//!   `tolerance` (C_L, mm) or `axis_tolerance_deg` (tool axis) is made
//!   linear (both its ends become breaks) and the runs are refitted: a long
//!   line next to short curved blocks keeps its line instead of bulging.
//!   A run of one segment is exactly the linear interpolation (C_L line,
//!   normalised linear interpolation of u).

/// Options of the smooth interpolation.
#[derive(Debug, Clone, Copy)]
pub struct SplineOptions {
    /// Maximum deviation of the spline from a block's chord, mm; segments that
    /// would deviate more are kept linear.
    pub tolerance: f64,
    /// Turning angle (C_L chords, or tool axes of consecutive blocks) above
    /// which a block point is a corner, degrees.
    pub corner_deg: f64,
    /// Maximum angle between the splined tool axis and the normalised linear
    /// interpolation of the block axes, degrees; segments over it stay linear.
    pub axis_tolerance_deg: f64,
}

impl Default for SplineOptions {
    fn default() -> Self {
        SplineOptions { tolerance: 5e-3, corner_deg: 10.0, axis_tolerance_deg: 0.1 }
    }
}

/// Gauss–Legendre 5-point nodes and weights on [0, 1].
const GL_X: [f64; 5] =
    [0.046_910_077_030_668, 0.230_765_344_947_158_5, 0.5, 0.769_234_655_052_841_5, 0.953_089_922_969_332];
const GL_W: [f64; 5] = [
    0.118_463_442_528_094_5,
    0.239_314_335_249_683_2,
    0.284_444_444_444_444_4,
    0.239_314_335_249_683_2,
    0.118_463_442_528_094_5,
];

/// One spline segment: y_c(x) = c[c][0] + c[c][1] x + c[c][2] x² + c[c][3] x³
/// for the six components [x, y, z, i, j, k], x ∈ [0, d] (chord parameter).
#[derive(Debug, Clone, Copy)]
pub struct Segment {
    pub c: [[f64; 4]; 6],
    /// Chord length (parameter length), mm.
    pub d: f64,
    /// Arc length of C_L over the segment, mm.
    pub len: f64,
}

impl Segment {
    #[inline]
    fn value(&self, x: f64) -> [f64; 6] {
        std::array::from_fn(|k| {
            let c = &self.c[k];
            c[0] + x * (c[1] + x * (c[2] + x * c[3]))
        })
    }

    /// |dC_L/dx|.
    #[inline]
    fn speed(&self, x: f64) -> f64 {
        let mut s2 = 0.0;
        for k in 0..3 {
            let c = &self.c[k];
            let d = c[1] + x * (2.0 * c[2] + x * 3.0 * c[3]);
            s2 += d * d;
        }
        s2.sqrt()
    }

    /// C_L arc length from 0 to x (Gauss–Legendre, smooth in x).
    #[inline]
    fn arc(&self, x: f64) -> f64 {
        let mut acc = 0.0;
        for (xi, wi) in GL_X.iter().zip(GL_W.iter()) {
            acc += wi * self.speed(xi * x);
        }
        acc * x
    }

    /// Parameter x at arc length `l` from the segment start (Newton).
    #[inline]
    fn locate(&self, l: f64) -> f64 {
        if l <= 0.0 {
            return 0.0;
        }
        if l >= self.len {
            return self.d;
        }
        let mut x = l * self.d / self.len;
        for _ in 0..12 {
            let f = self.arc(x) - l;
            let dx = f / self.speed(x).max(1e-300);
            x = (x - dx).clamp(0.0, self.d);
            if dx.abs() <= 1e-15 * (1.0 + self.d) {
                break;
            }
        }
        x
    }

    /// The six splined components at arc length `l` from the segment start.
    #[inline]
    pub fn eval_arc(&self, l: f64) -> [f64; 6] {
        self.value(self.locate(l))
    }
}

/// The fitted spline: one segment per block move, and which block points are
/// breaks (spline ends).
#[derive(Debug, Clone)]
pub struct Spline {
    pub segments: Vec<Segment>,
    /// Per point: true at the path ends, corners and linear-segment ends.
    pub breaks: Vec<bool>,
    /// Number of segments kept linear because the spline left the tolerance.
    pub linear_segments: usize,
    /// Per segment: kept linear (a run of one segment, both ends breaks).
    pub linear: Vec<bool>,
    /// Per segment: max angle of its interpolated tool axis from the linear
    /// interpolation of the block axes, rad.
    pub axis_deviation: Vec<f64>,
    /// Max distance of the C_L spline from its chord over all segments, mm.
    pub max_deviation: f64,
    /// Max angle of the splined tool axis from the linear interpolation, rad.
    pub max_axis_deviation: f64,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    norm(c).atan2(dot(a, b))
}

/// Natural cubic spline of one run of points `p[i0..=i1]` (six components)
/// with knots spaced by `d` (chord lengths); writes the segments i0..i1.
fn fit_run(pts: &[[f64; 6]], d: &[f64], i0: usize, i1: usize, out: &mut [[[f64; 4]; 6]]) {
    let m = i1 - i0; // segments
                     // Second derivatives M at the points, natural ends (M = 0).
    let mut mm = vec![[0.0f64; 6]; m + 1];
    if m >= 2 {
        // Thomas algorithm on the interior points 1..m−1.
        let n = m - 1;
        let mut cp = vec![0.0f64; n];
        let mut dp = vec![[0.0f64; 6]; n];
        for r in 0..n {
            let j = i0 + r + 1;
            let (ha, hb) = (d[j - 1], d[j]);
            let diag = 2.0 * (ha + hb);
            let rhs: [f64; 6] =
                std::array::from_fn(|k| 6.0 * ((pts[j + 1][k] - pts[j][k]) / hb - (pts[j][k] - pts[j - 1][k]) / ha));
            if r == 0 {
                cp[r] = hb / diag;
                dp[r] = rhs.map(|v| v / diag);
            } else {
                let den = diag - ha * cp[r - 1];
                cp[r] = hb / den;
                dp[r] = std::array::from_fn(|k| (rhs[k] - ha * dp[r - 1][k]) / den);
            }
        }
        for r in (0..n).rev() {
            let next = if r + 1 < n { mm[r + 2] } else { [0.0; 6] };
            mm[r + 1] = std::array::from_fn(|k| dp[r][k] - cp[r] * next[k]);
        }
    }
    for s in 0..m {
        let j = i0 + s;
        let h = d[j];
        out[j] = std::array::from_fn(|k| {
            let (y0, y1, m0, m1) = (pts[j][k], pts[j + 1][k], mm[s][k], mm[s + 1][k]);
            [y0, (y1 - y0) / h - h * (2.0 * m0 + m1) / 6.0, 0.5 * m0, (m1 - m0) / (6.0 * h)]
        });
    }
}

/// Deviation of segment `c` from its chord: (C_L distance, mm; tool-axis angle
/// to the normalised linear interpolation of the block axes, rad), sampled at
/// 16 points. `axis` maps the six components to the unit tool axis.
fn deviation(
    c: &[[f64; 4]; 6],
    h: f64,
    p0: &[f64; 6],
    p1: &[f64; 6],
    axis: &dyn Fn(&[f64; 6]) -> [f64; 3],
) -> (f64, f64) {
    let (u0, u1) = (axis(p0), axis(p1));
    let (a, b) = ([p0[0], p0[1], p0[2]], [p1[0], p1[1], p1[2]]);
    let ab = sub(b, a);
    let l2 = dot(ab, ab).max(1e-300);
    let (mut dev, mut dang) = (0.0f64, 0.0f64);
    for q in 1..16 {
        let f = q as f64 / 16.0;
        let x = f * h;
        let v: [f64; 6] = std::array::from_fn(|k| c[k][0] + x * (c[k][1] + x * (c[k][2] + x * c[k][3])));
        let p = [v[0], v[1], v[2]];
        let t = (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0);
        let foot = [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]];
        dev = dev.max(norm(sub(p, foot)));
        let ul = [u0[0] + f * (u1[0] - u0[0]), u0[1] + f * (u1[1] - u0[1]), u0[2] + f * (u1[2] - u0[2])];
        dang = dang.max(angle(axis(&v), ul));
    }
    (dev, dang)
}

/// Fits the spline through `pts` (per block point: C_L x, y, z, then three
/// orientation components, e.g. the tool axis or joint angles; consecutive C_L
/// distinct). `axis` maps a six-component value to the unit tool axis (for
/// the corner and tolerance tests).
pub fn fit(pts: &[[f64; 6]], opts: &SplineOptions, axis: &dyn Fn(&[f64; 6]) -> [f64; 3]) -> Spline {
    fit_with_breaks(pts, opts, axis, &vec![false; pts.len()])
}

/// [`fit`] with breaks imposed at the points where `forced` is true (e.g.
/// both ends of a rapid, which stays straight).
pub fn fit_with_breaks(
    pts: &[[f64; 6]],
    opts: &SplineOptions,
    axis: &dyn Fn(&[f64; 6]) -> [f64; 3],
    forced: &[bool],
) -> Spline {
    let n = pts.len();
    assert!(n >= 2 && forced.len() == n);
    let cl = |i: usize| [pts[i][0], pts[i][1], pts[i][2]];
    let ua = |i: usize| axis(&pts[i]);
    let d: Vec<f64> = (0..n - 1).map(|i| norm(sub(cl(i + 1), cl(i)))).collect();
    let corner = opts.corner_deg.to_radians();
    let mut breaks = vec![false; n];
    breaks[0] = true;
    breaks[n - 1] = true;
    for (i, b) in breaks.iter_mut().enumerate().take(n - 1).skip(1) {
        let turn = angle(sub(cl(i), cl(i - 1)), sub(cl(i + 1), cl(i)));
        // Tool-axis "corner": the axis turns by more than the corner angle
        // within one block.
        let ut = angle(ua(i - 1), ua(i)).max(angle(ua(i), ua(i + 1)));
        if turn > corner || ut > corner || forced[i] {
            *b = true;
        }
    }
    let ang_tol = opts.axis_tolerance_deg.to_radians();
    let mut coef = vec![[[0.0f64; 4]; 6]; n - 1];
    let mut linear = vec![false; n - 1];
    loop {
        let mut i0 = 0;
        for (i, &b) in breaks.iter().enumerate().skip(1) {
            if b {
                fit_run(pts, &d, i0, i, &mut coef);
                i0 = i;
            }
        }
        let mut changed = false;
        for s in 0..n - 1 {
            if linear[s] {
                continue;
            }
            let (dev, dang) = deviation(&coef[s], d[s], &pts[s], &pts[s + 1], axis);
            if dev > opts.tolerance || dang > ang_tol {
                linear[s] = true;
                if !(breaks[s] && breaks[s + 1]) {
                    breaks[s] = true;
                    breaks[s + 1] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    let (mut max_dev, mut max_ang) = (0.0f64, 0.0f64);
    let mut axis_deviation = Vec::with_capacity(n - 1);
    let segments: Vec<Segment> = (0..n - 1)
        .map(|s| {
            let (dev, dang) = deviation(&coef[s], d[s], &pts[s], &pts[s + 1], axis);
            max_dev = max_dev.max(dev);
            max_ang = max_ang.max(dang);
            axis_deviation.push(dang);
            let mut seg = Segment { c: coef[s], d: d[s], len: 0.0 };
            seg.len = seg.arc(d[s]);
            seg
        })
        .collect();
    let linear_segments = linear.iter().filter(|&&l| l).count();
    Spline {
        segments,
        breaks,
        linear_segments,
        linear,
        axis_deviation,
        max_deviation: max_dev,
        max_axis_deviation: max_ang,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(p: &[f64; 6]) -> [f64; 3] {
        let n = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5]).sqrt();
        [p[3] / n, p[4] / n, p[5] / n]
    }

    fn circle(r: f64, n: usize, span: f64) -> Vec<[f64; 6]> {
        (0..n)
            .map(|i| {
                let t = span * i as f64 / (n - 1) as f64;
                [r * t.cos(), r * t.sin(), 0.0, 0.0, 0.0, 1.0]
            })
            .collect()
    }

    #[test]
    fn interpolates_points_and_is_c2() {
        let pts = circle(20.0, 50, 2.0);
        let sp = fit(&pts, &SplineOptions::default(), &unit);
        for (s, seg) in sp.segments.iter().enumerate() {
            let a = seg.eval_arc(0.0);
            let b = seg.eval_arc(seg.len);
            for k in 0..3 {
                assert!((a[k] - pts[s][k]).abs() < 1e-12 && (b[k] - pts[s + 1][k]).abs() < 1e-9);
            }
        }
        // C²: first and second derivatives agree at the interior knots.
        for s in 0..sp.segments.len() - 1 {
            let (p, q) = (&sp.segments[s], &sp.segments[s + 1]);
            for k in 0..3 {
                let c = &p.c[k];
                let d1 = c[1] + 2.0 * c[2] * p.d + 3.0 * c[3] * p.d * p.d;
                let d2 = 2.0 * c[2] + 6.0 * c[3] * p.d;
                assert!((d1 - q.c[k][1]).abs() < 1e-9 && (d2 - 2.0 * q.c[k][2]).abs() < 1e-9);
            }
        }
        // Away from the natural ends, close to the circle (much closer than
        // the chords' sagitta); the end segments deviate about 1.1 sagitta.
        let sag = 20.0 * (1.0 - (1.0f64 / 49.0).cos());
        for seg in &sp.segments[6..43] {
            for f in 1..8 {
                let p = seg.eval_arc(seg.len * f as f64 / 8.0);
                assert!(((p[0] * p[0] + p[1] * p[1]).sqrt() - 20.0).abs() < 0.01 * sag);
            }
        }
        assert!(sp.max_deviation < 1.2 * sag && sp.max_deviation > 0.9 * sag, "{} vs {sag}", sp.max_deviation);
        assert_eq!(sp.linear_segments, 0);
    }

    #[test]
    fn arc_length_inversion() {
        let pts = circle(5.0, 8, 3.0);
        let sp = fit(&pts, &SplineOptions::default(), &unit);
        let seg = &sp.segments[3];
        for f in 0..=10 {
            let l = seg.len * f as f64 / 10.0;
            let x = seg.locate(l);
            assert!((seg.arc(x) - l).abs() < 1e-12);
        }
    }

    #[test]
    fn corners_and_long_lines_stay_linear() {
        // A sharp corner is a break.
        let pts =
            vec![[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 30.0, 0.0, 0.0, 0.0, 1.0], [0.0, 30.0, 30.0, 0.0, 0.0, 1.0]];
        let sp = fit(&pts, &SplineOptions::default(), &unit);
        assert!(sp.breaks.iter().all(|&b| b));
        assert!(sp.max_deviation < 1e-12);
        // A 40 mm line followed by a fine arc: the line must not bulge.
        let mut pts = vec![[-40.0, 0.0, 0.0, 0.0, 0.0, 1.0]];
        for i in 0..40 {
            let t = 0.02 * i as f64;
            pts.push([10.0 * t.sin(), 10.0 * (1.0 - t.cos()), 0.0, 0.0, 0.0, 1.0]);
        }
        let sp = fit(&pts, &SplineOptions::default(), &unit);
        assert!(sp.max_deviation <= SplineOptions::default().tolerance);
        assert!(sp.linear_segments >= 1);
    }
}
