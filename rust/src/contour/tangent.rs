//! Finite-difference tangents of a sampled path, parametrised by chord
//! length (the (1.10) tangent and the exact estimator's tangents of the C_C
//! path), and the normalised interpolation of unit vectors.

use crate::tool::{axpy, dot, norm, scale, sub, unit, V3};

/// Unit tangent at `p2` of the parabola through p0, p1, p2 parametrised by
/// chord length (second-order backward difference, non-uniform). Without p0
/// (first step, or after a standstill): the tangent at p2 of the circular arc
/// leaving p1 along `f1` (the chord reflected: exact on lines and circles), or
/// the chord itself when `f1` is unknown. `None` when the last chord is
/// shorter than `tiny`.
#[inline(always)]
pub(super) fn tangent_back(p0: Option<V3>, p1: V3, p2: V3, f1: Option<V3>, tiny: f64) -> Option<V3> {
    let d2 = sub(p2, p1);
    let h2 = norm(d2);
    if h2.is_nan() || h2 <= tiny {
        return None;
    }
    if let Some(p0) = p0 {
        let d1 = sub(p1, p0);
        let h1 = norm(d1);
        if h1 > tiny {
            // derivative = (h1+2h2)/(h2(h1+h2)) p2 − (h1+h2)/(h1h2) p1 + h2/(h1(h1+h2)) p0
            //            = d2·(h1+2h2)/(h2(h1+h2)) − d1·h2/(h1(h1+h2))   (rewritten on chords)
            let s = h1 + h2;
            let a = (h1 + 2.0 * h2) / (h2 * s);
            let b = -h2 / (h1 * s);
            return unit([a * d2[0] + b * d1[0], a * d2[1] + b * d1[1], a * d2[2] + b * d1[2]], 0.0);
        }
    }
    let c = scale(d2, 1.0 / h2);
    if let Some(f1) = f1 {
        let cf = dot(c, f1);
        if cf > 0.5 {
            return unit(axpy(scale(c, 2.0 * cf), -1.0, f1), 0.0);
        }
    }
    Some(c)
}

/// `tangent_back(p0, p1, ·, f1, tiny)` as the fixed point reads it: a positive
/// multiple of the same tangent (the fixed point uses only its direction), with
/// what does not depend on p2 computed once per vertex. The parabola's
/// coefficients multiplied by h2·(h1 + h2) and the arc rule by h2²: one square
/// root per evaluation (h2) instead of three, no division.
#[derive(Clone, Copy)]
pub(super) struct BackTangent {
    d1: V3,
    /// h1 of the parabola, 0 without p0 (or with h1 ≤ tiny: the arc rule).
    h1: f64,
    ih1: f64,
    f1: Option<V3>,
    tiny2: f64,
}

impl BackTangent {
    #[inline(always)]
    pub(super) fn new(p0: Option<V3>, p1: V3, f1: Option<V3>, tiny: f64) -> BackTangent {
        let (d1, h1) = match p0 {
            Some(p0) => {
                let d1 = sub(p1, p0);
                let h1 = norm(d1);
                if h1 > tiny {
                    (d1, h1)
                } else {
                    ([0.0; 3], 0.0)
                }
            }
            None => ([0.0; 3], 0.0),
        };
        BackTangent { d1, h1, ih1: if h1 > 0.0 { 1.0 / h1 } else { 0.0 }, f1, tiny2: tiny * tiny }
    }

    /// The tangent at p2 = p1 + d2, from the last chord d2 (see `Estim::pass`).
    #[inline(always)]
    pub(super) fn chord_dir(&self, d2: V3) -> Option<V3> {
        let q2 = dot(d2, d2);
        if q2.is_nan() || q2 <= self.tiny2 {
            return None; // h2 ≤ tiny or NaN
        }
        if self.h1 > 0.0 {
            // (h1 + 2h2)·d2 − (h2²/h1)·d1
            let h2 = q2.sqrt();
            return Some(axpy(scale(d2, self.h1 + 2.0 * h2), -q2 * self.ih1, self.d1));
        }
        if let Some(f1) = self.f1 {
            // c = d2/h2, c·f1 > 0.5: 2(c·f1)c − f1, times h2²
            let df = dot(d2, f1);
            if df > 0.0 && df * df > 0.25 * q2 {
                return Some(axpy(scale(d2, 2.0 * df), -q2, f1));
            }
        }
        Some(d2)
    }
}

/// Unit tangent at `p3` of the cubic through pa, p0, p1, p2, p3 ... parametrised
/// by cumulative chord length (third-order backward difference, non-uniform):
/// the exact estimator's tangent over chords of `min_chord`, long enough for the
/// second-order error of the parabola to show. `None` when a chord is shorter
/// than `tiny`.
#[cfg(test)]
fn tangent_back3(pa: V3, p0: V3, p1: V3, p2: V3, tiny: f64) -> Option<V3> {
    let (d1, d2, d3) = (sub(p0, pa), sub(p1, p0), sub(p2, p1));
    let (h1, h2, h3) = (norm(d1), norm(d2), norm(d3));
    if !(h1 > tiny && h2 > tiny && h3 > tiny) {
        return None;
    }
    // nodes t = −(h1+h2+h3), −(h2+h3), −h3, 0; derivative at 0 of the Lagrange cubic
    let t = [-(h1 + h2 + h3), -(h2 + h3), -h3, 0.0];
    let p = [pa, p0, p1, p2];
    let mut g = [0.0; 3];
    for i in 0..4 {
        let w = if i == 3 {
            (0..3).map(|m| 1.0 / (t[3] - t[m])).sum::<f64>()
        } else {
            let mut num = 1.0;
            let mut den = 1.0;
            for m in 0..4 {
                if m != i {
                    den *= t[i] - t[m];
                    if m != 3 {
                        num *= t[3] - t[m];
                    }
                }
            }
            num / den
        };
        g = axpy(g, w, p[i]);
    }
    unit(g, 0.0)
}

/// `tangent_back3(pa, p0, p1, ·, tiny)` as the fixed point reads it: a positive
/// multiple of the same tangent, the Lagrange weights in closed form over the
/// node spacings (times the product of their denominators: no division), with
/// what does not depend on the last point computed once per vertex.
#[derive(Clone, Copy)]
pub(super) struct BackTangent3 {
    /// pa − p1, p0 − p1
    a: V3,
    b: V3,
    h2: f64,
    h12: f64,
    /// h1·h2·(h1 + h2)
    k: f64,
    tiny2: f64,
    /// false when a chord pa–p0 or p0–p1 is shorter than tiny (no tangent)
    ok: bool,
}

impl BackTangent3 {
    #[inline(always)]
    pub(super) fn new(pa: V3, p0: V3, p1: V3, tiny: f64) -> BackTangent3 {
        let (h1, h2) = (norm(sub(p0, pa)), norm(sub(p1, p0)));
        let h12 = h1 + h2;
        BackTangent3 {
            a: sub(pa, p1),
            b: sub(p0, p1),
            h2,
            h12,
            k: h1 * h2 * h12,
            tiny2: tiny * tiny,
            ok: h1 > tiny && h2 > tiny,
        }
    }

    /// The tangent at p3 = p1 + d3, from the last chord d3.
    #[inline(always)]
    pub(super) fn chord_dir(&self, d3: V3) -> Option<V3> {
        let q3 = dot(d3, d3);
        if !(self.ok && q3 > self.tiny2) {
            return None; // a chord ≤ tiny, or NaN
        }
        // nodes −T1, −T2, −T3, 0 (T3 = h3, T2 = h2 + h3, T1 = h1 + h2 + h3); the
        // weights of pa, p0, p3 times D = h1 h2 (h1+h2) T1 T2 T3 (they sum to 0:
        // taken relative to p1): −h2 T2² T3², (h1+h2) T1² T3², h1 h2 (h1+h2)(T2T3 + T1T3 + T1T2)
        let h3 = q3.sqrt();
        let (t1, t2) = (self.h12 + h3, self.h2 + h3);
        let wa = -self.h2 * t2 * t2 * q3;
        let wb = self.h12 * t1 * t1 * q3;
        let w3 = self.k * (t2 * h3 + t1 * h3 + t1 * t2);
        Some([
            wa * self.a[0] + wb * self.b[0] + w3 * d3[0],
            wa * self.a[1] + wb * self.b[1] + w3 * d3[1],
            wa * self.a[2] + wb * self.b[2] + w3 * d3[2],
        ])
    }
}

/// Unit tangent at `p0` of the parabola through p0, p1, p2 (forward difference).
pub(super) fn tangent_fwd(p0: V3, p1: V3, p2: Option<V3>, tiny: f64) -> Option<V3> {
    let d1 = sub(p1, p0);
    let h1 = norm(d1);
    if h1.is_nan() || h1 <= tiny {
        return None;
    }
    if let Some(p2) = p2 {
        let d2 = sub(p2, p1);
        let h2 = norm(d2);
        if h2 > tiny {
            // derivative at p0 = d1·(2h1+h2)/(h1(h1+h2)) − d2·h1/(h2(h1+h2))
            let s = h1 + h2;
            let a = (2.0 * h1 + h2) / (h1 * s);
            let b = -h1 / (h2 * s);
            return unit([a * d1[0] + b * d2[0], a * d1[1] + b * d2[1], a * d1[2] + b * d2[2]], 0.0);
        }
    }
    Some(scale(d1, 1.0 / h1))
}

#[inline(always)]
pub(super) fn nlerp(a: V3, b: V3, lam: f64) -> V3 {
    let v = axpy(a, lam, sub(b, a));
    unit(v, 1e-300).unwrap_or(a)
}

/// `nlerp` returning the end values themselves at λ = 0 and 1 (bit for bit).
#[inline(always)]
pub(super) fn nlerp_exact(a: V3, b: V3, lam: f64) -> V3 {
    if lam <= 0.0 {
        a
    } else if lam >= 1.0 {
        b
    } else {
        nlerp(a, b, lam)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangents_are_exact_on_parabolas() {
        // chord-length parametrisation is exact on straight lines with any spacing
        let p = |s: f64| [1.0 + 0.6 * s, 2.0 - 0.8 * s, 0.5];
        let t = tangent_back(Some(p(0.0)), p(0.3), p(1.0), None, 0.0).unwrap();
        assert!(norm(sub(t, [0.6, -0.8, 0.0])) < 1e-15);
        let t = tangent_fwd(p(0.0), p(0.1), Some(p(0.7)), 0.0).unwrap();
        assert!(norm(sub(t, [0.6, -0.8, 0.0])) < 1e-15);
        // equal chords on a circle: backward 3-point error is O(Δ²)
        let c = |a: f64| [a.cos(), a.sin(), 0.0];
        let d = 0.01;
        let t = tangent_back(Some(c(-2.0 * d)), c(-d), c(0.0), None, 0.0).unwrap();
        assert!((t[0]).abs() < d * d, "{t:?}");
    }

    #[test]
    fn back_tangent_direction_equals_tangent_back() {
        // The fixed point's tangent (`BackTangent::dir`, unnormalised) must point
        // along `tangent_back` in every branch: parabola (p0 given), arc rule
        // (no p0, f1 within 60° of the chord), plain chord (f1 far off or
        // absent), a p0 closer than `tiny`, and a last chord shorter than `tiny`.
        let tiny = 1e-12;
        let f1 = unit([1.0, 0.2, 0.0], 0.0);
        let cases: [(Option<V3>, V3, V3, Option<V3>); 6] = [
            (Some([0.0, 0.0, 0.0]), [0.3, 0.05, 0.01], [0.7, 0.2, 0.03], f1),
            (Some([0.0, 0.0, 0.0]), [1e-3, 2e-4, 0.0], [5e-3, 1.5e-3, 1e-4], None),
            (None, [0.0, 0.0, 0.0], [0.5, 0.2, 0.0], f1),
            (None, [0.0, 0.0, 0.0], [-0.1, 0.5, 0.0], f1),
            (Some([0.0, 0.0, 0.0]), [1e-14, 0.0, 0.0], [0.4, 0.1, 0.0], f1),
            (None, [0.0, 0.0, 0.0], [0.2, -0.3, 0.1], None),
        ];
        for (i, (p0, p1, p2, f)) in cases.into_iter().enumerate() {
            let want = tangent_back(p0, p1, p2, f, tiny).unwrap();
            let got = unit(BackTangent::new(p0, p1, f, tiny).chord_dir(sub(p2, p1)).unwrap(), 0.0).unwrap();
            assert!(norm(sub(got, want)) < 1e-14, "case {i}: {got:?} vs {want:?}");
        }
        assert!(tangent_back(None, [0.0; 3], [1e-13, 0.0, 0.0], f1, tiny).is_none());
        assert!(BackTangent::new(None, [0.0; 3], f1, tiny).chord_dir([1e-13, 0.0, 0.0]).is_none());
    }

    #[test]
    fn back_tangent3_direction_equals_tangent_back3() {
        // `BackTangent3::dir` (closed-form weights, unnormalised) points along
        // the Lagrange cubic's `tangent_back3`, on uneven and µm chords; none
        // when a chord is shorter than `tiny`.
        let tiny = 1e-12;
        let cases: [[V3; 4]; 4] = [
            [[0.0, 0.0, 0.0], [0.1, 0.01, 0.0], [0.2, 0.04, 0.01], [0.3, 0.09, 0.03]],
            [[0.0, 0.0, 0.0], [0.05, 0.0, 0.002], [0.3, 0.02, 0.0], [0.41, 0.05, -0.01]],
            [[1.0, 2.0, 3.0], [1.0 + 2e-6, 2.0, 3.0], [1.0 + 3e-6, 2.0 + 1e-6, 3.0], [1.0 + 5e-6, 2.0 + 1.5e-6, 3.0]],
            [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.1, 0.0], [0.0, 0.1, 0.0]],
        ];
        for (i, [pa, p0, p1, p2]) in cases.into_iter().enumerate() {
            let want = tangent_back3(pa, p0, p1, p2, tiny).unwrap();
            let got = unit(BackTangent3::new(pa, p0, p1, tiny).chord_dir(sub(p2, p1)).unwrap(), 0.0).unwrap();
            // case 2: µm chords 3.7 mm from the origin; tangent_back3 sums the
            // weighted points themselves (weights ~1/h: ~1e-9 of cancellation
            // error), BackTangent3 their offsets from p1 (exact in z here)
            let tol = if i == 2 { 1e-8 } else { 1e-12 };
            assert!(norm(sub(got, want)) < tol, "case {i}: {got:?} vs {want:?}");
        }
        let got = BackTangent3::new(cases[2][0], cases[2][1], cases[2][2], tiny)
            .chord_dir(sub(cases[2][3], cases[2][2]))
            .unwrap();
        assert!(got[2] == 0.0);
        let (pa, p0, p1) = ([0.0; 3], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]);
        assert!(BackTangent3::new(pa, p0, p1, tiny).chord_dir(sub([0.2 + 1e-13, 0.0, 0.0], p1)).is_none());
        assert!(BackTangent3::new(pa, pa, p1, tiny).chord_dir(sub([0.3, 0.0, 0.0], p1)).is_none());
    }
}
