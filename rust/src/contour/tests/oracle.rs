//! The contour-error engine as it was before the speed work of issue 4
//! (commit 869fb33), frozen: the slow, straightforward oracle that the tests
//! compare the optimised `ContourReference` against (see `tests` below for
//! what is compared how closely). Test-only; do not optimise or fix this file — a change
//! of behaviour belongs in the `contour` stage and in these tests' expectations.
#![allow(dead_code)]

use rayon::prelude::*;

use super::{ContourOptions, ContourResult, Estimator, PointErrors};
use crate::errors::{OgaError, Result};
use crate::tool::{add, axpy, cross, dot, norm, scale, sub, unit, Tool, ToolPose, V3};

/// Largest feed difference (rad) between the cubic and the parabola solutions
/// of the exact estimator for the cubic to be kept (see `Estim::pass`).
const CUBIC_TOL: f64 = 1e-3;

const FP_TOL: f64 = 1e-10; // mm, fixed-point convergence on C_C
const FP_MAX_ITER: usize = 30;

// ---------------------------------------------------------------- tangents

/// Unit tangent at `p2` of the parabola through p0, p1, p2 parametrised by
/// chord length (second-order backward difference, non-uniform). Without p0
/// (first step, or after a standstill): the tangent at p2 of the circular arc
/// leaving p1 along `f1` (the chord reflected: exact on lines and circles), or
/// the chord itself when `f1` is unknown. `None` when the last chord is
/// shorter than `tiny`.
#[inline(always)]
fn tangent_back(p0: Option<V3>, p1: V3, p2: V3, f1: Option<V3>, tiny: f64) -> Option<V3> {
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

/// Unit tangent at `p3` of the cubic through pa, p0, p1, p2, p3 ... parametrised
/// by cumulative chord length (third-order backward difference, non-uniform):
/// the exact estimator's tangent over chords of `min_chord`, long enough for the
/// second-order error of the parabola to show. `None` when a chord is shorter
/// than `tiny`.
#[inline(always)]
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

/// Unit tangent at `p0` of the parabola through p0, p1, p2 (forward difference).
fn tangent_fwd(p0: V3, p1: V3, p2: Option<V3>, tiny: f64) -> Option<V3> {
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
fn nlerp(a: V3, b: V3, lam: f64) -> V3 {
    let v = axpy(a, lam, sub(b, a));
    unit(v, 1e-300).unwrap_or(a)
}

/// `nlerp` returning the end values themselves at λ = 0 and 1 (bit for bit).
#[inline(always)]
fn nlerp_exact(a: V3, b: V3, lam: f64) -> V3 {
    if lam <= 0.0 {
        a
    } else if lam >= 1.0 {
        b
    } else {
        nlerp(a, b, lam)
    }
}

// ------------------------------------------------------ contact estimation

/// Result of one contact-point estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub cc: V3,
    pub n: V3,
    pub f: V3,
    /// 0: estimated, 2: exact iteration did not converge and the (1.10) value was
    /// kept (or no normal could be built).
    pub flag: u8,
}

const NAN3: V3 = [f64::NAN; 3];

/// Geometry of the contact-point estimates.
#[derive(Debug, Clone, Copy)]
struct Estim {
    tool: Tool,
    pose: ToolPose,
    estimator: Estimator,
    /// Shortest chord of the exact estimator's tangent (mm), see `pass`.
    min_chord: f64,
}

impl Estim {
    #[inline(always)]
    fn contact_for(&self, cl: V3, u: V3, f: V3) -> Option<(V3, V3)> {
        let n = self.pose.normal(u, f)?;
        let d = self.tool.cc_offset(u, n)?;
        Some((axpy(cl, 1.0, d), n))
    }

    /// Contact points of an ordered run of reference vertices (`cl`, `u`, their
    /// (1.10) feeds `f_cl`), causally; `f_first` is the feed of the first one.
    ///
    /// Exact estimator: the fixed point f → n → C_C → f = tangent of the C_C
    /// path, the tangent being the parabola through C_C(f) and the two earlier
    /// contact points found *by arc length*: p1 the latest vertex at least
    /// `min_chord` of C_L arc length behind, p0 the latest at least `min_chord`
    /// behind p1 (without p0: the circular arc leaving p1 along its feed). On a
    /// path whose vertices are `min_chord` apart or more these are the two
    /// previous vertices. With consecutive vertices a few µm apart (slow feeds,
    /// stops) a C_C error e perpendicular to the path turns the tangent by e/h
    /// and moves the next contact point by r·e/h along it: the iteration
    /// amplifies rounding into mm jumps (seen: recovered tilt up to 66°).
    fn pass(&self, cl: &[V3], u: &[V3], f_cl: &[V3], f_first: V3) -> Vec<Contact> {
        let nv = cl.len();
        let mut out: Vec<Contact> = Vec::with_capacity(nv);
        let mut s = Vec::with_capacity(nv);
        let mut acc = 0.0;
        let mut fcor = [0.0; 3];
        let (mut j1, mut j0, mut ja) = (0usize, 0usize, 0usize);
        let bad = Contact { cc: NAN3, n: NAN3, f: NAN3, flag: 2 };
        for i in 0..nv {
            if i > 0 {
                acc += norm(sub(cl[i], cl[i - 1]));
            }
            s.push(acc);
            let f0 = f_cl[i];
            if i == 0 {
                out.push(match self.contact_for(cl[0], u[0], f_first) {
                    Some((cc, n)) => Contact { cc, n, f: f_first, flag: 0 },
                    None => bad,
                });
                fcor = sub(f_first, f0);
                continue;
            }
            let (cc0, n0) = match self.contact_for(cl[i], u[i], f0) {
                Some(x) => x,
                None => {
                    out.push(bad);
                    fcor = [0.0; 3];
                    continue;
                }
            };
            let c0 = Contact { cc: cc0, n: n0, f: f0, flag: 0 };
            if self.estimator == Estimator::Thesis {
                out.push(c0);
                continue;
            }
            while j1 + 1 < i && s[i] - s[j1 + 1] >= self.min_chord {
                j1 += 1;
            }
            while j0 + 1 < j1 && s[j1] - s[j0 + 1] >= self.min_chord {
                j0 += 1;
            }
            while ja + 1 < j0 && s[j0] - s[ja + 1] >= self.min_chord {
                ja += 1;
            }
            let p0 = if j0 < j1 && s[j1] - s[j0] >= self.min_chord { Some(out[j0].cc) } else { None };
            // the cubic only where the vertices are sparser than consecutive ones
            let pa = if p0.is_some() && j1 + 1 < i && ja < j0 && s[j0] - s[ja] >= self.min_chord {
                Some(out[ja].cc)
            } else {
                None
            };
            let (p1, f1) = (out[j1].cc, out[j1].f);
            let t0 = match unit(cross(f0, n0), 1e-12) {
                Some(t) => t,
                None => {
                    out.push(Contact { flag: 2, ..c0 });
                    fcor = [0.0; 3];
                    continue;
                }
            };
            let w0 = cross(t0, f0);
            // start from the (1.10) value turned by the previous vertex's correction
            let a0 = match unit(add(f0, fcor), 1e-12) {
                Some(v) if dot(v, f0) > 0.1 => dot(v, w0) / dot(v, f0),
                _ => 0.0,
            };
            let step = s[i] - s[j1];
            // The parabola over chords of `min_chord` is robust (G1 corners at
            // stops included) but second order: on a smooth dense path its
            // tangent is off by ~1e-4 rad (C_C moved along the path by ~1 µm).
            // The cubic is third order but at corners has spurious solutions:
            // it is kept only when within CUBIC_TOL of the parabola's solution.
            let parab = self.fixed_point(f0, w0, a0, step, |cc| tangent_back(p0, p1, cc, Some(f1), 1e-12), cl[i], u[i]);
            let sol = match (pa, p0, parab) {
                (Some(pa), Some(p0), Some(cp)) => {
                    let a_p = dot(cp.f, w0) / dot(cp.f, f0);
                    match self.fixed_point(f0, w0, a_p, step, |cc| tangent_back3(pa, p0, p1, cc, 1e-12), cl[i], u[i]) {
                        Some(c3) if norm(sub(c3.f, cp.f)) < CUBIC_TOL => Some(c3),
                        _ => Some(cp),
                    }
                }
                _ => parab,
            };
            match sol {
                Some(c) => {
                    fcor = sub(c.f, f0);
                    out.push(c);
                }
                // keep the last correction: the next vertex starts where this one should have
                None => out.push(Contact { flag: 2, ..c0 }),
            }
        }
        out
    }

    /// Fixed point f → n (1.16) → C_C (1.9) → f = dC_C/ds in the plane (f0, w0):
    /// f(α) = cos α f0 + sin α w0, solved for G(α) = angle of the new tangent − α
    /// = 0 by the secant method (a plain iteration contracts slowly when the
    /// first steps move C_C by more than the sample spacing: the contact point
    /// then slides on the tool sphere, off the tangent line). `None` when it
    /// does not converge or leaves the admissible feed directions.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn fixed_point(
        &self,
        f0: V3,
        w0: V3,
        a_start: f64,
        step: f64,
        tangent: impl Fn(V3) -> Option<V3>,
        cl: V3,
        u: V3,
    ) -> Option<Contact> {
        let lever = self.tool.corner_radius() + self.tool.radial_offset() / self.pose.tilt.sin().abs().max(1e-3) + 1.0;
        let tol = FP_TOL / lever; // rad
        let eval = |a: f64| -> Option<(f64, Contact)> {
            // f(a) = (f0 + a w0)/‖·‖, a = tan of the in-plane angle (no trigonometry)
            let f = scale(axpy(f0, a, w0), 1.0 / (1.0 + a * a).sqrt());
            let (cc, n) = self.contact_for(cl, u, f)?;
            let g = tangent(cc)?;
            let gf = dot(g, f0);
            // a tangent pointing backwards (C_C behind the previous point) is flagged as a jump
            let ga = if gf > 1e-3 { dot(g, w0) / gf } else { a + 1e3 };
            Some((ga - a, Contact { cc, n, f, flag: 0 }))
        };
        let ok = Some;
        if let Some(c) = Self::secant(&eval, a_start, tol) {
            return ok(c);
        }
        // Rare (start-up without a carried correction, strongly curved paths):
        // scan around the start for a sign change of G and solve inside that
        // bracket (Illinois). The scan step moves C_C by a fifth of a sample step.
        let da = (0.2 * step / lever).clamp(1e-7, 0.025);

        let mut prev: Option<(f64, f64)> = None;
        let mut best: Option<((f64, f64), (f64, f64))> = None;
        for i in -80..=80 {
            let a = a_start + da * i as f64;
            match eval(a) {
                Some((g, _)) if g.abs() < 1.0 => {
                    if let Some((pa, pg)) = prev {
                        if (pg <= 0.0) != (g <= 0.0) {
                            let d = (0.5 * (pa + a) - a_start).abs();
                            if best.map_or(true, |((ba, _), (bb, _))| d < (0.5 * (ba + bb) - a_start).abs()) {
                                best = Some(((pa, pg), (a, g)));
                            }
                        }
                    }
                    prev = Some((a, g));
                }
                _ => prev = None,
            }
        }
        let ((mut a0, mut g0), (mut a1, mut g1)) = best?;
        let mut side = 0;
        for _ in 0..60 {
            let a = (a0 * g1 - a1 * g0) / (g1 - g0);
            let (g, c) = eval(a)?;
            if g.abs() <= tol || (a1 - a0).abs() < 1e-15 {
                return ok(c);
            }
            if (g <= 0.0) == (g1 <= 0.0) {
                a1 = a;
                g1 = g;
                if side == -1 {
                    g0 *= 0.5;
                }
                side = -1;
            } else {
                a0 = a;
                g0 = g;
                if side == 1 {
                    g1 *= 0.5;
                }
                side = 1;
            }
        }
        None
    }

    /// Secant iteration on G from `a_start`; `None` when it does not converge.
    #[inline(always)]
    fn secant(eval: &impl Fn(f64) -> Option<(f64, Contact)>, a_start: f64, tol: f64) -> Option<Contact> {
        let (mut a0, (mut g0, c0)) = (a_start, eval(a_start)?);
        if g0.abs() <= tol {
            return Some(c0);
        }
        if g0.abs() > 1.0 {
            return None; // the start itself is behind the previous contact point
        }
        let mut a1 = a0 + g0;
        let (mut g1, mut c1) = eval(a1)?;
        let mut tries = 0;
        while g1.abs() > 1.0 && tries < 20 {
            a1 = 0.5 * (a0 + a1);
            (g1, c1) = eval(a1)?;
            tries += 1;
        }
        for _ in 0..FP_MAX_ITER {
            if g1.abs() <= tol {
                return Some(c1);
            }
            let den = g1 - g0;
            if den == 0.0 || !den.is_finite() {
                return None;
            }
            let step = (-g1 * (a1 - a0) / den).clamp(-0.2, 0.2);
            a0 = a1;
            g0 = g1;
            a1 += step;
            (g1, c1) = eval(a1)?;
            // C_C pushed behind the previous contact point reverses the tangent:
            // G jumps by about π. Back off towards the last good iterate.
            let mut tries = 0;
            while g1.abs() > 1.0 && tries < 20 {
                a1 = 0.5 * (a0 + a1);
                (g1, c1) = eval(a1)?;
                tries += 1;
            }
        }
        None
    }
}

// ------------------------------------------------------------- reference

/// A reference path with its estimated contact points and normals, built once
/// and shared read-only by the metric and the searches.
#[derive(Debug, Clone)]
pub struct OracleReference {
    tool: Tool,
    pose: ToolPose,
    opts: ContourOptions,
    est: Estim,
    // per polyline vertex
    cl: Vec<V3>,
    u: Vec<V3>,
    f_cl: Vec<V3>,
    cc: Vec<V3>,
    n: Vec<V3>,
    f: Vec<V3>,
    flags: Vec<u8>,
    /// Cumulative C_L arc length per vertex (mm).
    s_cl: Vec<f64>,
    // segment caches: direction and 1/|d|² (0 for a zero-length segment)
    cc_d: Vec<V3>,
    cc_il2: Vec<f64>,
    cl_d: Vec<V3>,
    cl_il2: Vec<f64>,
    // per sample
    vertex_of_sample: Vec<u32>,
    first_sample_of_vertex: Vec<u32>,
    cl_sample: Vec<V3>,
}

/// Row `k` of an (N, 6) [x, y, z, i, j, k] array as (C_L, unit u), validated.
fn read_pose(name: &str, rows: &[f64], k: usize) -> Result<(V3, V3)> {
    let r = &rows[6 * k..6 * k + 6];
    if let Some(j) = r.iter().position(|v| !v.is_finite()) {
        return Err(OgaError::input_at(name, k, format!("non-finite value in column {j}")));
    }
    let u = [r[3], r[4], r[5]];
    let l = norm(u);
    if (l - 1.0).abs() > 1e-3 {
        return Err(OgaError::input_at(
            name,
            k,
            format!("tool axis (columns 3..6) must be a unit vector, its norm is {l}"),
        ));
    }
    Ok(([r[0], r[1], r[2]], scale(u, 1.0 / l)))
}

fn check_rows(name: &str, rows: &[f64]) -> Result<usize> {
    if rows.len() % 6 != 0 {
        return Err(OgaError::input(name, "must have 6 columns [x, y, z, i, j, k]"));
    }
    Ok(rows.len() / 6)
}

impl OracleReference {
    /// Builds the reference from `ref_clu`, row-major (N, 6) [x, y, z, i, j, k].
    pub fn new(
        ref_clu: &[f64],
        tool: Tool,
        tilt_deg: f64,
        yaw_deg: f64,
        opts: ContourOptions,
    ) -> Result<OracleReference> {
        let tool = tool.validated()?;
        let pose = ToolPose::from_degrees(tilt_deg, yaw_deg, &tool)?;
        opts.validate()?;
        let n_s = check_rows("ref_clu", ref_clu)?;
        if n_s < 2 {
            return Err(OgaError::input("ref_clu", format!("needs at least 2 samples, got {n_s}")));
        }
        let est = Estim { tool, pose, estimator: opts.estimator, min_chord: opts.min_chord };
        let mut cl = Vec::with_capacity(n_s);
        let mut u = Vec::with_capacity(n_s);
        let mut vertex_of_sample = Vec::with_capacity(n_s);
        let mut first_sample_of_vertex = Vec::with_capacity(n_s);
        let mut cl_sample = Vec::with_capacity(n_s);
        for k in 0..n_s {
            let (p, uk) = read_pose("ref_clu", ref_clu, k)?;
            cl_sample.push(p);
            if let Some(&last) = cl.last() {
                let step = norm(sub(p, last));
                if step < opts.min_step {
                    if !opts.drop_standstill {
                        return Err(OgaError::input_at(
                            "ref_clu",
                            k,
                            format!(
                                "zero-length reference segment: C_L moved {step:.3e} mm (< min_step = {:.1e} mm) since the previous sample; \
                                 drop standstill samples or pass drop_standstill=True",
                                opts.min_step
                            ),
                        ));
                    }
                    vertex_of_sample.push((cl.len() - 1) as u32);
                    continue;
                }
            }
            vertex_of_sample.push(cl.len() as u32);
            first_sample_of_vertex.push(k as u32);
            cl.push(p);
            u.push(uk);
        }
        let nv = cl.len();
        if nv < 2 {
            return Err(OgaError::input("ref_clu", "the reference does not move (fewer than 2 distinct C_L points)"));
        }
        // (1.10) feed of the C_L path, used for the flank plane (1.23)
        let mut f_cl = Vec::with_capacity(nv);
        f_cl.push(tangent_fwd(cl[0], cl[1], cl.get(2).copied(), 0.0).unwrap());
        for i in 1..nv {
            let p0 = if i >= 2 { Some(cl[i - 2]) } else { None };
            let prev = f_cl[i - 1];
            f_cl.push(tangent_back(p0, cl[i - 1], cl[i], Some(prev), 0.0).unwrap());
        }
        let mut s_cl = Vec::with_capacity(nv);
        let mut acc = 0.0;
        for i in 0..nv {
            if i > 0 {
                acc += norm(sub(cl[i], cl[i - 1]));
            }
            s_cl.push(acc);
        }
        let mut r = OracleReference {
            tool,
            pose,
            opts,
            est,
            cl,
            u,
            f_cl,
            cc: vec![[0.0; 3]; nv],
            n: vec![[0.0; 3]; nv],
            f: vec![[0.0; 3]; nv],
            flags: vec![0; nv],
            s_cl,
            cc_d: Vec::new(),
            cc_il2: Vec::new(),
            cl_d: Vec::new(),
            cl_il2: Vec::new(),
            vertex_of_sample,
            first_sample_of_vertex,
            cl_sample,
        };
        r.estimate_contacts(tilt_deg, yaw_deg)?;
        if r.est.estimator == Estimator::Exact && tool.needs_v() && r.n_not_converged() > 0 {
            // With a flat part the contact point moves by (R − r)/sin θt per radian
            // of feed error and the fixed point can be ill-posed (the tangent
            // through C_C(f) follows f). Mixing estimators along one path would be
            // worse than either: the whole path uses (1.10). See `estimator()`.
            r.est.estimator = Estimator::Thesis;
            r.opts.estimator = Estimator::Thesis;
            r.estimate_contacts(tilt_deg, yaw_deg)?;
        }
        let seg = |p: &[V3]| -> (Vec<V3>, Vec<f64>) {
            let d: Vec<V3> = p.windows(2).map(|w| sub(w[1], w[0])).collect();
            let il2 = d.iter().map(|d| {
                let l2 = dot(*d, *d);
                if l2 > 1e-24 {
                    1.0 / l2
                } else {
                    0.0
                }
            });
            let il2 = il2.collect();
            (d, il2)
        };
        (r.cc_d, r.cc_il2) = seg(&r.cc);
        (r.cl_d, r.cl_il2) = seg(&r.cl);
        Ok(r)
    }

    /// Reference contact points, causally vertex by vertex (`Estim::pass`). The
    /// feed at vertex 0 has no history: for (1.10) it is the forward tangent of
    /// the C_L path; for the exact estimator it comes from a backward pass over
    /// the first vertices (the reversed path with the tilt negated — the same
    /// tool axes — from the first vertex m ≥ 64 at ≥ 64·`min_chord` of arc
    /// length, or N−1, down to 0), so that the start-up transient of the causal
    /// estimate decays before vertex 0 instead of after it.
    fn estimate_contacts(&mut self, tilt_deg: f64, yaw_deg: f64) -> Result<()> {
        let nv = self.cl.len();
        let e = self.est;
        let fail = |i: usize| {
            OgaError::input_at(
                "ref_clu",
                self.first_sample_of_vertex[i] as usize,
                "cannot estimate the contact point: no normal (tool axis parallel to the feed, or u = n for a tool with a flat part)",
            )
        };
        let mut f0 = self.f_cl[0];
        // arc length over which a cold start's transient is left to decay: 64
        // vertices, and at least 64 chords of the exact estimator
        let decay = 64.0 * e.min_chord;
        if e.estimator == Estimator::Exact {
            let rev = Estim { pose: ToolPose::from_degrees(-tilt_deg, yaw_deg, &self.tool)?, ..e };
            let mut m = (nv - 1).min(64);
            while m + 1 < nv && self.s_cl[m] < decay {
                m += 1;
            }
            let rcl: Vec<V3> = (0..=m).rev().map(|i| self.cl[i]).collect();
            let ru: Vec<V3> = (0..=m).rev().map(|i| self.u[i]).collect();
            let mut rf: Vec<V3> = Vec::with_capacity(m + 1);
            rf.push(scale(self.f_cl[m], -1.0));
            for t in 1..=m {
                let p0 = if t >= 2 { Some(rcl[t - 2]) } else { None };
                let prev = rf[t - 1];
                rf.push(tangent_back(p0, rcl[t - 1], rcl[t], Some(prev), 0.0).unwrap_or(prev));
            }
            let back = rev.pass(&rcl, &ru, &rf, rf[0]);
            if let Some(c) = back.last() {
                if c.flag == 0 && c.f.iter().all(|v| v.is_finite()) {
                    f0 = scale(c.f, -1.0);
                }
            }
        }
        // Causal pass. Long paths run in chunks of CHUNK vertices in parallel;
        // each chunk after the first starts at least WARM vertices (and `decay`
        // mm) early from a cold (1.10) start whose transient has died out (by
        // orders of magnitude) when the chunk begins. Chunk bounds do not depend
        // on the thread count.
        const CHUNK: usize = 16384;
        const WARM: usize = 64;
        let (cl, u, f_cl, s) = (&self.cl, &self.u, &self.f_cl, &self.s_cl);
        let chunks: Vec<Vec<Contact>> = if e.estimator == Estimator::Exact && nv > 2 * CHUNK {
            (0..nv.div_ceil(CHUNK))
                .into_par_iter()
                .map(|c| {
                    let keep = c * CHUNK;
                    let end = (keep + CHUNK).min(nv);
                    if c == 0 {
                        e.pass(&cl[..end], &u[..end], &f_cl[..end], f0)
                    } else {
                        let mut start = keep - WARM;
                        while start > 0 && s[keep] - s[start] < decay {
                            start -= 1;
                        }
                        let mut v = e.pass(&cl[start..end], &u[start..end], &f_cl[start..end], f_cl[start]);
                        v.drain(..keep - start);
                        v
                    }
                })
                .collect()
        } else {
            vec![e.pass(cl, u, f_cl, f0)]
        };
        for (i, c) in chunks.into_iter().flatten().enumerate() {
            if !c.cc.iter().all(|v| v.is_finite()) {
                return Err(fail(i));
            }
            self.cc[i] = c.cc;
            self.n[i] = c.n;
            self.f[i] = c.f;
            self.flags[i] = c.flag;
        }
        Ok(())
    }

    pub fn n_samples(&self) -> usize {
        self.vertex_of_sample.len()
    }
    pub fn n_vertices(&self) -> usize {
        self.cl.len()
    }
    pub fn tool(&self) -> Tool {
        self.tool
    }
    pub fn pose(&self) -> ToolPose {
        self.pose
    }
    pub fn options(&self) -> ContourOptions {
        self.opts
    }
    /// The estimator actually used (the exact one falls back to (1.10) for a
    /// whole path of a toric/flat tool when its fixed point fails somewhere).
    pub fn estimator(&self) -> Estimator {
        self.est.estimator
    }
    /// Reference contact points per polyline vertex.
    pub fn cc(&self) -> &[V3] {
        &self.cc
    }
    pub fn normals(&self) -> &[V3] {
        &self.n
    }
    pub fn feeds(&self) -> &[V3] {
        &self.f
    }
    pub fn tool_axes(&self) -> &[V3] {
        &self.u
    }
    pub fn vertex_of_sample(&self) -> &[u32] {
        &self.vertex_of_sample
    }
    /// Number of reference vertices whose exact iteration was abandoned for (1.10).
    pub fn n_not_converged(&self) -> usize {
        self.flags.iter().filter(|&&f| f == 2).count()
    }

    /// A fresh actual state for sample 0, tracking from segment `segment`.
    pub fn initial_state(&self, segment: usize) -> OracleState {
        self.initial_state_at(0, segment)
    }

    /// A fresh actual state for sample `k`, tracking from segment `segment` (a
    /// polyline segment index; see `vertex_of_sample`). Its first match scans
    /// the whole reference window (the segment only breaks ties).
    pub fn initial_state_at(&self, k: usize, segment: usize) -> OracleState {
        let seg = segment.min(self.cl.len() - 2) as u32;
        OracleState { k, seg_c: seg, lam_c: 0.0, seg_l: seg, lam_l: 0.0, fresh: true }
    }

    /// Segment range of the reference window (2.21)–(2.22) for sample k.
    #[inline(always)]
    fn window(&self, k: usize) -> (usize, usize) {
        let ns = self.vertex_of_sample.len();
        let k = k.min(ns - 1);
        let lo_s = k.saturating_sub(self.opts.window_back);
        let hi_s = (k + self.opts.window_ahead).min(ns - 1);
        let nseg = self.cl.len() - 1;
        let lo = (self.vertex_of_sample[lo_s] as usize).min(nseg - 1);
        let hi = (self.vertex_of_sample[hi_s] as usize).saturating_sub(1).clamp(lo, nseg - 1);
        (lo, hi)
    }

    /// The actual contact point of (C_L, u) whose ε_L foot point is at λ on
    /// reference segment j: (1.9) with n from (1.16) for the actual tool axis and
    /// the reference feed interpolated at the foot point (see the module docs).
    #[inline(always)]
    fn actual_cc(&self, j: usize, lam: f64, cl: V3, u: V3) -> V3 {
        // Within `min_step` of a vertex the feed is the vertex's own: reference
        // standstill samples (closer than that) were merged into it, and a short
        // segment at a corner would otherwise turn the feed by a sizeable part
        // of the corner angle for a sub-µm offset. Linear in between (continuous).
        let len = norm(self.cl_d[j]);
        let m = self.opts.min_step;
        let lam = if len > 2.0 * m {
            ((lam * len - m) / (len - 2.0 * m)).clamp(0.0, 1.0)
        } else if lam < 0.5 {
            0.0
        } else {
            1.0
        };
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

    /// The matches of one actual sample: (ε_L segment, λ, C_L − foot, actual C_C,
    /// ε_C segment, λ, C_C − foot). Updates the state.
    #[inline(always)]
    fn match_sample(&self, st: &mut OracleState, cl: V3, u: V3) -> (usize, f64, V3, V3, usize, f64, V3) {
        let (lo, hi) = self.window(st.k);
        let (jl, laml, el) = if st.fresh {
            scan(&self.cl, &self.cl_d, &self.cl_il2, st.seg_l as usize, lo, hi, cl)
        } else {
            // second seed: the segment leaving the reference vertex of this sample
            let ns = self.vertex_of_sample.len();
            let vk = self.vertex_of_sample[st.k.min(ns - 1)] as usize;
            track(&self.cl, &self.cl_d, &self.cl_il2, st.seg_l as usize, vk, lo, hi, cl)
        };
        let cc = self.actual_cc(jl, laml, cl, u);
        // ε_C: from the ε_L match (same vertex numbering), which is independent of C_C
        let (j, lam, e) = track(&self.cc, &self.cc_d, &self.cc_il2, jl, jl, lo, hi, cc);
        st.seg_l = jl as u32;
        st.lam_l = laml;
        st.seg_c = j as u32;
        st.lam_c = lam;
        st.fresh = false;
        st.k += 1;
        (jl, laml, el, cc, j, lam, e)
    }

    /// Signed ε_C (1.21) of C_C − foot `e` at λ on segment j.
    #[inline(always)]
    fn signed(&self, j: usize, lam: f64, e: V3) -> f64 {
        // (1.21) with the normal interpolated at the foot point; normalising it
        // would not change the sign
        let nf = axpy(self.n[j], lam, sub(self.n[j + 1], self.n[j]));
        let d = norm(e);
        if dot(nf, e) < 0.0 {
            -d
        } else {
            d
        }
    }

    /// ε_C part of one actual sample (the function the searches call). Updates
    /// the state; returns (signed ε_C, actual C_C, segment).
    #[inline(always)]
    pub fn step_cc(&self, st: &mut OracleState, cl: V3, u: V3) -> (f64, V3, usize) {
        let (_, _, _, cc, j, lam, e) = self.match_sample(st, cl, u);
        (self.signed(j, lam, e), cc, j)
    }

    /// All errors of one actual sample (ε_C exactly as `step_cc` computes it).
    #[inline(always)]
    pub fn step(&self, st: &mut OracleState, cl: V3, u: V3) -> PointErrors {
        let k = st.k.min(self.cl_sample.len() - 1);
        let (jl, lam, e, cc, seg, lam_c, e_c) = self.match_sample(st, cl, u);
        let eps_c = self.signed(seg, lam_c, e_c);
        let ur = nlerp(self.u[jl], self.u[jl + 1], lam);
        let eps_u = dot(ur, u).clamp(-1.0, 1.0).acos().to_degrees();
        let e_t = norm(sub(self.cl_sample[k], cl));
        let (mut eps_fl, mut eps_fh, mut eps_f) = (f64::NAN, f64::NAN, f64::NAN);
        if let Some(hh) = self.opts.flank_height {
            let fp = nlerp(self.f_cl[jl], self.f_cl[jl + 1], lam);
            if let Some(np) = unit(cross(ur, fp), 1e-12) {
                // e = C_L^a − foot; C_H^a − foot = e + H u^a
                eps_fl = dot(np, e).abs();
                eps_fh = dot(np, axpy(e, hh, u)).abs();
                eps_f = eps_fl.max(eps_fh);
            }
        }
        PointErrors {
            eps_c,
            eps_l: norm(e),
            eps_u,
            e_t,
            cc,
            segment: self.first_sample_of_vertex[seg] as usize,
            eps_fl,
            eps_fh,
            eps_f,
        }
    }

    /// Per-sample errors of a whole actual path (row-major (N, 6), N = the
    /// number of reference samples).
    pub fn evaluate(&self, act_clu: &[f64]) -> Result<ContourResult> {
        let n = check_rows("act_clu", act_clu)?;
        if n != self.n_samples() {
            return Err(OgaError::input(
                "act_clu",
                format!(
                    "has {n} samples but the reference has {}: both must be sampled at the same instants",
                    self.n_samples()
                ),
            ));
        }
        let mut poses = Vec::with_capacity(n);
        for k in 0..n {
            poses.push(read_pose("act_clu", act_clu, k)?);
        }
        let mut st = self.initial_state(0);
        let mut out = ContourResult::with_capacity(n, self.opts.flank_height.is_some());
        for (cl, u) in poses {
            let p = self.step(&mut st, cl, u);
            out.push(&p);
        }
        Ok(out)
    }

    /// Runs the state through actual samples (history before a horizon).
    pub fn advance(&self, st: &mut OracleState, act_clu: &[f64]) -> Result<()> {
        let n = check_rows("history", act_clu)?;
        for k in 0..n {
            let (cl, u) = read_pose("history", act_clu, k)?;
            self.step(st, cl, u);
        }
        Ok(())
    }

    /// Batch entry point for the searches: Σ ε_C² over the horizon for each
    /// candidate, every candidate starting from the same state `start` (a copy
    /// of the state after the already simulated samples). `candidates` is
    /// row-major (n_cand, horizon, 6); `out` gets n_cand sums. No allocation per
    /// point; rayon over candidates; deterministic (no reduction across
    /// threads). A candidate with a non-finite value gets +∞. Candidates' tool
    /// axes are assumed to be unit vectors (FKT output).
    pub fn sum_sq_batch(&self, start: &OracleState, candidates: &[f64], horizon: usize, out: &mut [f64]) -> Result<()> {
        if horizon == 0 {
            out.iter_mut().for_each(|o| *o = 0.0);
            return Ok(());
        }
        let stride = horizon * 6;
        if candidates.len() != stride * out.len() {
            return Err(OgaError::input(
                "candidates",
                format!("has {} values, expected n_cand·horizon·6 = {}·{}·6", candidates.len(), out.len(), horizon),
            ));
        }
        if start.seg_c as usize + 1 >= self.cl.len() {
            return Err(OgaError::input("start", "segment index beyond the reference"));
        }
        out.par_iter_mut().zip(candidates.par_chunks(stride)).for_each(|(o, c)| {
            *o = self.sum_sq_one(start, c);
        });
        Ok(())
    }

    /// Σ ε_C² of one candidate (sequential; what `sum_sq_batch` runs per candidate).
    #[inline]
    pub fn sum_sq_one(&self, start: &OracleState, cand: &[f64]) -> f64 {
        let mut st = *start;
        let mut acc = 0.0;
        for r in cand.chunks_exact(6) {
            let cl = [r[0], r[1], r[2]];
            // normalised exactly as `read_pose` does, so that the sums equal the metric's
            let u = [r[3], r[4], r[5]];
            let u = scale(u, 1.0 / norm(u));
            let (e, _, _) = self.step_cc(&mut st, cl, u);
            acc += e * e;
        }
        if acc.is_finite() {
            acc
        } else {
            f64::INFINITY
        }
    }
}

#[inline(always)]
fn seg_dist(pts: &[V3], d: &[V3], il2: &[f64], j: usize, p: V3) -> (f64, f64, V3) {
    let w = sub(p, pts[j]);
    let lam = (dot(w, d[j]) * il2[j]).clamp(0.0, 1.0);
    let e = axpy(w, -lam, d[j]);
    (dot(e, e), lam, e)
}

/// Segments looked at beyond the current one when descending forward (ties and
/// zero-length or µm segments near stops) and backward.
const LOOK_AHEAD: usize = 4;
const LOOK_BACK: usize = 2;

/// Local descent from `j` inside [lo, hi]: forward while one of the next
/// `LOOK_AHEAD` segments is closer (the next one also when as close: a point at
/// a shared vertex moves on), else backward while one of the previous
/// `LOOK_BACK` is strictly closer. Returns (segment, (d², λ, p − foot)).
#[inline(always)]
fn descend(pts: &[V3], d: &[V3], il2: &[f64], j: usize, lo: usize, hi: usize, p: V3) -> (usize, (f64, f64, V3)) {
    let mut j = j.clamp(lo, hi);
    let mut best = seg_dist(pts, d, il2, j, p);
    let mut moved = false;
    'fwd: loop {
        for m in 1..=LOOK_AHEAD {
            if j + m > hi {
                break;
            }
            let a = seg_dist(pts, d, il2, j + m, p);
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
                let a = seg_dist(pts, d, il2, j - m, p);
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

/// Closest segment inside [lo, hi] by local descent from `j0`; when the segment
/// `j1` (a second seed, e.g. the one of the sample index) is closer than that
/// result, the descent restarts from it, so that a tracker left behind (or
/// ahead) on a local minimum is pulled back. Amortised O(1). Returns
/// (segment, foot parameter λ ∈ [0, 1], p − foot).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn track(pts: &[V3], d: &[V3], il2: &[f64], j0: usize, j1: usize, lo: usize, hi: usize, p: V3) -> (usize, f64, V3) {
    let (mut j, mut best) = descend(pts, d, il2, j0, lo, hi, p);
    let j1 = j1.clamp(lo, hi);
    if j1 != j {
        let b = seg_dist(pts, d, il2, j1, p);
        if b.0 < best.0 {
            let (jb, bb) = descend(pts, d, il2, j1, lo, hi, p);
            if bb.0 < best.0 {
                (j, best) = (jb, bb);
            }
        }
    }
    (j, best.1, best.2)
}

/// Closest segment of the whole window [lo, hi] (first of equals, starting
/// with `j0`): the first match of a fresh state.
fn scan(pts: &[V3], d: &[V3], il2: &[f64], j0: usize, lo: usize, hi: usize, p: V3) -> (usize, f64, V3) {
    let mut j = j0.clamp(lo, hi);
    let mut best = seg_dist(pts, d, il2, j, p);
    for i in lo..=hi {
        let a = seg_dist(pts, d, il2, i, p);
        if a.0 < best.0 {
            j = i;
            best = a;
        }
    }
    (j, best.1, best.2)
}

/// State of the actual path after some samples: small and `Copy`, so that a
/// search snapshots it at instant k and evaluates every candidate from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleState {
    /// Index of the next sample.
    pub k: usize,
    /// Reference segment of the last ε_C match and its foot parameter.
    pub seg_c: u32,
    pub lam_c: f64,
    pub seg_l: u32,
    pub lam_l: f64,
    /// No sample matched yet: the first match scans the window.
    fresh: bool,
}

impl OracleState {
    pub fn segment(&self) -> usize {
        self.seg_c as usize
    }
}

#[cfg(test)]
mod tests {
    //! The optimised engine against this frozen one, on paths that exercise
    //! every branch: the chunked parallel reference pass, the cubic tangent,
    //! yaw, toric and flat tools, merged standstill samples, fresh starts and
    //! trackers pulled back.
    //! * Reference contact points (1.9)/(1.16) of both estimators: within
    //!   REF_TOL = 10·FP_TOL (the exact estimator's fixed point is solved
    //!   differently since, to the same tolerance), except the first 64·min_chord
    //!   mm of a path starting with steps < min_chord, where the estimator was
    //!   changed on purpose (see `compare`).
    //! * Given the same contact points (`ContourReference::with_contacts`):
    //!   ε_C (1.18)–(1.21) with the same segments, ε_L (1.6), ε_u (1.8), e_t
    //!   (1.5), flank ε_F (1.24)–(1.26), the actual C_C and the searches' Σε_C²,
    //!   within 1e-12 mm (1e-12 deg for ε_u).
    use super::*;
    use crate::contour::ContourReference;

    const TOL: f64 = 1e-12;
    /// Reference contact points: the fixed point is solved to FP_TOL (1e-10 mm
    /// on C_C); the same equation solved from a history that differs by
    /// rounding, or by another iteration, lands within a few FP_TOL.
    const REF_TOL: f64 = 10.0 * FP_TOL;

    /// CAM direction: (C_L, u) rows from a curve `c(s)` (its unit tangent is the
    /// feed), the normal being the part of `up` orthogonal to the feed.
    fn cam_rows(tool: Tool, tilt: f64, yaw: f64, s: &[f64], c: impl Fn(f64) -> V3, up: V3) -> Vec<f64> {
        let pose = ToolPose::from_degrees(tilt, yaw, &tool).unwrap();
        let mut out = Vec::with_capacity(6 * s.len());
        for &si in s {
            let h = 1e-5;
            let f = unit(sub(c(si + h), c(si - h)), 0.0).unwrap();
            let n = unit(axpy(up, -dot(up, f), f), 0.0).unwrap();
            let u = pose.tool_axis(f, n);
            let cl = tool.cl_from_cc(c(si), u, n).unwrap();
            out.extend_from_slice(&[cl[0], cl[1], cl[2], u[0], u[1], u[2]]);
        }
        out
    }

    fn wavy(s: f64) -> V3 {
        [0.8 * (s / 7.0).sin(), s, 3.0 * (s / 12.0).sin() + (s / 4.0).sin()]
    }

    /// Actual path: the reference `lag` samples late, plus noise of amplitude
    /// `noise` (mm, deterministic) and, on [b0, b1), a bump of `bump` mm along z.
    fn actual(r: &[f64], lag: usize, noise: f64, bump: (usize, usize, f64)) -> Vec<f64> {
        let mut seed = 11u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let n = r.len() / 6;
        let mut a = Vec::with_capacity(r.len());
        for k in 0..n {
            let j = k.saturating_sub(lag);
            let row = &r[6 * j..6 * j + 6];
            let b = if (bump.0..bump.1).contains(&k) { bump.2 } else { 0.0 };
            // tilt the tool axis a little too (not a unit vector: read_pose normalises)
            let du = 1e-3 * rnd();
            a.extend_from_slice(&[
                row[0] + noise * rnd(),
                row[1] + noise * rnd(),
                row[2] + noise * rnd() + b,
                row[3] + du,
                row[4],
                row[5] * (1.0 + 1e-5),
            ]);
        }
        a
    }

    fn max_diff3(a: &[V3], b: &[V3]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| norm(sub(*x, *y))).fold(0.0, f64::max)
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| if x.to_bits() == y.to_bits() { 0.0 } else { (x - y).abs() }).fold(0.0, f64::max)
    }

    /// Builds both references and compares everything; returns the largest
    /// difference seen (mm) for the report of the caller.
    #[allow(clippy::too_many_arguments)]
    fn compare(
        name: &str,
        r: &[f64],
        a: &[f64],
        tool: Tool,
        tilt: f64,
        yaw: f64,
        opts: ContourOptions,
        expect_est: Estimator,
    ) -> f64 {
        let new = ContourReference::new(r, tool, tilt, yaw, opts).unwrap();
        let old = OracleReference::new(r, tool, tilt, yaw, opts).unwrap();
        assert_eq!(new.estimator(), expect_est, "{name}: estimator");
        assert_eq!(old.estimator(), expect_est, "{name}: oracle estimator");
        assert_eq!(new.n_vertices(), old.n_vertices(), "{name}");
        assert_eq!(new.vertex_of_sample(), old.vertex_of_sample(), "{name}");
        // The reference contact points. Two intended changes of the estimator
        // since the oracle was frozen:
        // * the first vertices of a path without a chord of `min_chord` behind
        //   them (a path starting with steps < min_chord) take the backward
        //   pass's feeds instead of an ill-posed fixed point over the short
        //   chord (`Estim::pass`); until the start-up difference has decayed
        //   (the first `decay` = 64·min_chord mm) they are not compared here —
        //   exact-answer tests cover them (`rest_start_*` in contour/tests.rs, the
        //   freeform_5axis tests in tests/test_contour.py);
        // * elsewhere the fixed point is the same equation solved to the same
        //   tolerance FP_TOL, so the points may move by a few FP_TOL.
        let nv = old.n_vertices();
        let decay = 64.0 * opts.min_chord;
        let changed_start = nv > 1 && old.s_cl[1] < opts.min_chord && old.estimator() == Estimator::Exact;
        let from = if changed_start { old.s_cl.iter().position(|&x| x >= decay).unwrap_or(nv) } else { 0 };
        assert!(from < nv / 2, "{name}: the compared part of the reference is too short");
        let d_ref = max_diff3(&new.cc()[from..], &old.cc()[from..])
            .max(max_diff3(&new.normals()[from..], &old.normals()[from..]))
            .max(max_diff3(&new.feeds()[from..], &old.feeds()[from..]));
        assert!(d_ref <= REF_TOL, "{name}: reference contact points differ by {d_ref:e} (from vertex {from})");
        if changed_start {
            assert!(new.n_not_converged() <= old.n_not_converged(), "{name}: vertices not converged");
        } else {
            assert_eq!(new.n_not_converged(), old.n_not_converged(), "{name}: vertices not converged");
        }
        eprintln!("{name}: reference contacts within {d_ref:e} mm of the oracle's from vertex {from} of {nv}");

        // Everything downstream of the contact points, bit for bit: the new
        // engine built on the oracle's contact points.
        let given = crate::contour::GivenContacts {
            estimator: old.estimator(),
            cc: old.cc(),
            n: old.normals(),
            f: old.feeds(),
            flags: &old.flags,
        };
        let new = ContourReference::with_contacts(r, tool, tilt, yaw, opts, given).unwrap();
        assert_eq!(max_diff3(new.cc(), old.cc()), 0.0, "{name}: given contacts");

        let (rn, ro) = (new.evaluate(a).unwrap(), old.evaluate(a).unwrap());
        assert_eq!(rn.segment, ro.segment, "{name}: ε_C segments");
        let mut d = d_ref;
        for (what, x, y) in [
            ("eps_c", &rn.eps_c, &ro.eps_c),
            ("eps_l", &rn.eps_l, &ro.eps_l),
            ("eps_u", &rn.eps_u, &ro.eps_u),
            ("e_t", &rn.e_t, &ro.e_t),
            ("eps_fl", &rn.eps_fl, &ro.eps_fl),
            ("eps_fh", &rn.eps_fh, &ro.eps_fh),
            ("eps_f", &rn.eps_f, &ro.eps_f),
        ] {
            let dd = max_diff(x, y);
            assert!(dd <= TOL, "{name}: {what} differs by {dd:e}");
            d = d.max(dd);
        }
        let dc = max_diff3(&rn.cc, &ro.cc);
        assert!(dc <= TOL, "{name}: actual C_C differs by {dc:e}");
        d = d.max(dc);

        // the searches' entry point, from states advanced through a history
        let n = a.len() / 6;
        let h = 25.min(n / 4);
        for k0 in [0, n / 3, n - h] {
            let mut sn = new.initial_state_at(k0.saturating_sub(50), k0.saturating_sub(60));
            let mut so = old.initial_state_at(k0.saturating_sub(50), k0.saturating_sub(60));
            new.advance(&mut sn, &a[6 * k0.saturating_sub(50)..6 * k0]).unwrap();
            old.advance(&mut so, &a[6 * k0.saturating_sub(50)..6 * k0]).unwrap();
            assert_eq!((sn.k, sn.seg_l, sn.seg_c), (so.k, so.seg_l, so.seg_c), "{name}: state at {k0}");
            let mut cands = Vec::new();
            for c in 0..6 {
                for row in a[6 * k0..6 * (k0 + h)].chunks_exact(6) {
                    let dz = 0.004 * (c as f64 - 2.5);
                    cands.extend_from_slice(&[row[0], row[1] - dz, row[2] + dz, row[3], row[4], row[5]]);
                }
            }
            let (mut on, mut oo) = (vec![0.0; 6], vec![0.0; 6]);
            new.sum_sq_batch(&sn, &cands, h, &mut on).unwrap();
            old.sum_sq_batch(&so, &cands, h, &mut oo).unwrap();
            for (x, y) in on.iter().zip(&oo) {
                // Σ ε² over h samples: a 1e-12 mm change of each ε moves it by ≤ 2·Σ|ε|·1e-12
                let bound = TOL * (2.0 * (h as f64 * y).sqrt() + 1e-12);
                assert!((x - y).abs() <= bound, "{name}: Σε² at {k0}: {x} vs {y}");
            }
        }
        eprintln!("{name}: largest difference to the oracle {d:e} mm");
        d
    }

    #[test]
    fn equals_oracle_long_path_chunked_reference() {
        // > 2 chunks of the parallel reference pass; 0.3 mm spacing (parabola tangent)
        let tool = Tool::ball(5.0).unwrap();
        let s: Vec<f64> = (0..40_000).map(|k| 0.3 * k as f64).collect();
        let r = cam_rows(tool, 5.0, 0.0, &s, wavy, [0.0, 0.0, 1.0]);
        let opts = ContourOptions::default();
        for (noise, bump) in [(0.01, (0, 0, 0.0)), (0.1, (20_000, 20_040, 2.0))] {
            let a = actual(&r, 4, noise, bump);
            compare("long path", &r, &a, tool, 5.0, 0.0, opts, Estimator::Exact);
        }
        let a = actual(&r, 4, 0.01, (0, 0, 0.0));
        compare(
            "long path thesis",
            &r,
            &a,
            tool,
            5.0,
            0.0,
            ContourOptions { estimator: Estimator::Thesis, ..opts },
            Estimator::Thesis,
        );
    }

    #[test]
    fn equals_oracle_dense_path_cubic_yaw_flank() {
        // 0.02 mm spacing: the cubic tangent over min_chord; yaw ≠ 0; flank height
        let tool = Tool::ball(4.0).unwrap();
        let s: Vec<f64> = (0..6000).map(|k| 0.02 * k as f64 + 1e-4 * (k as f64 * 0.37).sin()).collect();
        let r = cam_rows(tool, 10.0, 15.0, &s, wavy, [0.2, 0.0, 1.0]);
        let a = actual(&r, 9, 0.003, (3000, 3100, -0.05));
        let opts = ContourOptions { flank_height: Some(20.0), ..Default::default() };
        compare("dense cubic yaw flank", &r, &a, tool, 10.0, 15.0, opts, Estimator::Exact);
    }

    #[test]
    fn equals_oracle_toric_flat_and_standstill() {
        let s: Vec<f64> = (0..3000).map(|k| 0.15 * k as f64).collect();
        for (tool, tilt) in [(Tool::toric(6.0, 2.0).unwrap(), 8.0), (Tool::flat(4.0).unwrap(), 5.0)] {
            let r = cam_rows(tool, tilt, 0.0, &s, wavy, [0.0, 0.0, 1.0]);
            let a = actual(&r, 3, 0.005, (0, 0, 0.0));
            let new = ContourReference::new(&r, tool, tilt, 0.0, ContourOptions::default()).unwrap();
            compare("toric/flat", &r, &a, tool, tilt, 0.0, ContourOptions::default(), new.estimator());
        }
        // stops: standstill samples at the start, the end and in the middle, with
        // µm creeping steps around the stop (merged into vertices, e_t per sample)
        let tool = Tool::ball(5.0).unwrap();
        let mut s = vec![0.0; 20];
        let mut x = 0.0;
        for k in 0..2000 {
            let v = if (900..1000).contains(&k) {
                0.0
            } else if (880..1020).contains(&k) {
                2e-7
            } else {
                0.2
            };
            x += v;
            s.push(x);
        }
        s.extend(std::iter::repeat(x).take(30));
        let r = cam_rows(tool, 5.0, 0.0, &s, wavy, [0.0, 0.0, 1.0]);
        let a = actual(&r, 5, 0.002, (0, 0, 0.0));
        let opts = ContourOptions { drop_standstill: true, ..Default::default() };
        compare("standstill", &r, &a, tool, 5.0, 0.0, opts, Estimator::Exact);
    }
}
