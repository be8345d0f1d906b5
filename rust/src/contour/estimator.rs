//! Reference contact points (thesis (1.9), (1.10), (1.16)): the feed vector
//! `f` per reference vertex, by (1.10) or by the fixed point f → n (1.16) →
//! C_C (1.9) → f = dC_C/ds of the exact estimator (module docs of `contour`,
//! "Tool contact points").

use std::str::FromStr;

use rayon::prelude::*;

use super::tangent::{BackTangent, BackTangent3};
use crate::errors::{OgaError, Result};
use crate::tool::{add, axpy, cross, dot, norm, scale, sub, unit, Tool, ToolPose, V3};

/// How the feed vector `f` is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// (1.10): tangent of the C_L path (reproduces the thesis).
    Thesis,
    /// Tangent of the estimated C_C path (fixed point), the default.
    Exact,
}

impl Estimator {
    pub fn as_str(self) -> &'static str {
        match self {
            Estimator::Exact => "exact",
            Estimator::Thesis => "thesis",
        }
    }
}

impl FromStr for Estimator {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<Estimator> {
        match s.to_ascii_lowercase().as_str() {
            "exact" => Ok(Estimator::Exact),
            "thesis" | "1.10" | "(1.10)" | "cl" => Ok(Estimator::Thesis),
            _ => {
                Err(OgaError::input("estimator", format!("unknown estimator {s:?} (expected \"exact\" or \"thesis\")")))
            }
        }
    }
}

/// Largest feed difference (rad) between the cubic and the parabola solutions
/// of the exact estimator for the cubic to be kept (see `Estim::pass`).
const CUBIC_TOL: f64 = 1e-3;

const FP_TOL: f64 = 1e-10; // mm, fixed-point convergence on C_C
const FP_MAX_ITER: usize = 30;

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

pub(super) const NAN3: V3 = [f64::NAN; 3];

/// Geometry of the contact-point estimates.
#[derive(Debug, Clone, Copy)]
pub(super) struct Estim {
    pub(super) tool: Tool,
    pub(super) pose: ToolPose,
    pub(super) estimator: Estimator,
    /// Shortest chord of the exact estimator's tangent (mm), see `pass`.
    pub(super) min_chord: f64,
    /// mm of C_C motion per radian of feed (corner radius plus the flat part
    /// seen through the tilt, + 1 mm): turns FP_TOL on C_C into a feed angle.
    pub(super) lever: f64,
}

/// Where `Estim::pass` writes the contacts of its run: vertices `skip..` into
/// `cc`, `n`, `f`, `flags` (indexed from `skip`); the first `skip` (a chunk's
/// warm-up, whose vertices the previous chunk owns) into `warm_cc` and
/// `warm_f` only, the history the pass reads back.
pub(super) struct Sink<'a> {
    pub(super) skip: usize,
    pub(super) warm_cc: &'a mut [V3],
    pub(super) warm_f: &'a mut [V3],
    pub(super) cc: &'a mut [V3],
    pub(super) n: &'a mut [V3],
    pub(super) f: &'a mut [V3],
    pub(super) flags: &'a mut [u8],
}

impl<'a> Sink<'a> {
    /// The sink cut into runs of `size` vertices (the last one shorter), with
    /// their indices, for parallel writers; no warm-up.
    pub(super) fn par_chunks(self, size: usize) -> impl IndexedParallelIterator<Item = (usize, Sink<'a>)> {
        let Sink { cc, n, f, flags, .. } = self;
        cc.par_chunks_mut(size)
            .zip(n.par_chunks_mut(size))
            .zip(f.par_chunks_mut(size))
            .zip(flags.par_chunks_mut(size))
            .enumerate()
            .map(|(c, (((cc, n), f), flags))| (c, Sink { skip: 0, warm_cc: &mut [], warm_f: &mut [], cc, n, f, flags }))
    }

    #[inline(always)]
    fn put(&mut self, i: usize, c: Contact) {
        if i < self.skip {
            self.warm_cc[i] = c.cc;
            self.warm_f[i] = c.f;
        } else {
            let k = i - self.skip;
            self.cc[k] = c.cc;
            self.n[k] = c.n;
            self.f[k] = c.f;
            self.flags[k] = c.flag;
        }
    }

    #[inline(always)]
    fn cc(&self, i: usize) -> V3 {
        if i < self.skip {
            self.warm_cc[i]
        } else {
            self.cc[i - self.skip]
        }
    }

    #[inline(always)]
    fn f(&self, i: usize) -> V3 {
        if i < self.skip {
            self.warm_f[i]
        } else {
            self.f[i - self.skip]
        }
    }
}

impl Estim {
    pub(super) fn new(tool: Tool, pose: ToolPose, estimator: Estimator, min_chord: f64) -> Estim {
        let lever = tool.corner_radius() + tool.radial_offset() / pose.tilt.sin().abs().max(1e-3) + 1.0;
        Estim { tool, pose, estimator, min_chord, lever }
    }

    /// The (1.10) contact point of every vertex into `out` (elementwise: in
    /// parallel); a vertex without a normal gets NaN and flag 2.
    pub(super) fn contacts_1_10(&self, cl: &[V3], u: &[V3], f_cl: &[V3], out: Sink<'_>) {
        const PAR: usize = 4096;
        out.par_chunks(PAR).for_each(|(c, Sink { cc, n, f, flags, .. })| {
            let o = c * PAR;
            for k in 0..cc.len() {
                let i = o + k;
                (cc[k], n[k], f[k], flags[k]) = match self.contact_for(cl[i], u[i], f_cl[i]) {
                    Some((p, nn)) => (p, nn, f_cl[i], 0),
                    None => (NAN3, NAN3, NAN3, 2),
                };
            }
        });
    }

    #[inline(always)]
    fn contact_for(&self, cl: V3, u: V3, f: V3) -> Option<(V3, V3)> {
        let n = self.pose.normal(u, f)?;
        let d = self.tool.cc_offset(u, n)?;
        Some((axpy(cl, 1.0, d), n))
    }

    /// Contact points of an ordered run of reference vertices (`cl`, `u`, their
    /// (1.10) feeds `f_cl`), causally; `head` holds the feeds of the first
    /// vertices (at least one: vertex 0's).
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
    /// `s` is the C_L arc length of the vertices (any origin).
    ///
    /// `held[i]` (empty: none): vertex i's feed was held from a neighbour (it
    /// does not cut, or ran along the tool axis: an approach, plunge or
    /// retract). It takes the (1.10) contact of that feed, and the vertices
    /// after it use no contact point from before it: a tangent through the
    /// approach's C_C path would turn the first feeds of the cut towards the
    /// approach (seen: contacts 3.9 mm off, ε_C off by 1 µm after a plunge).
    /// The cut restarts as the path starts, on the (1.10) feed until `min_chord`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn pass(
        &self,
        cl: &[V3],
        u: &[V3],
        f_cl: &[V3],
        s: &[f64],
        head: &[V3],
        held: &[bool],
        out: &mut Sink<'_>,
    ) {
        debug_assert!(self.estimator == Estimator::Exact && s.len() == cl.len());
        let nv = cl.len();
        let mut fcor = [0.0; 3];
        // dG/da of the previous vertex's secant (G varies slowly along the path):
        // the first secant step of the next vertex (−1: a plain fixed-point step)
        let mut slope = -1.0;
        // the previous vertex's solution − start (0: none), see `Plane::secant`
        let mut dprev = 0.0;
        let (mut j1, mut j0, mut ja) = (0usize, 0usize, 0usize);
        // (s, a) of the fixed-point solutions of the last vertices (latest
        // first), the last `run` of them at consecutive vertices up to this one
        let mut sol_hist = [(0.0f64, 0.0f64); 4];
        let mut run = 0usize;
        let bad = Contact { cc: NAN3, n: NAN3, f: NAN3, flag: 2 };
        // no contact point before this vertex is used (the last held feed's successor)
        let mut floor = 0usize;
        for i in 0..nv {
            let f0 = f_cl[i];
            let solved_run = run;
            run = 0;
            if i < head.len().max(1) {
                // the given feeds of the first vertices (vertex 0: its (1.10)
                // feed when none is given)
                let fh = head.get(i).copied().unwrap_or(f0);
                out.put(
                    i,
                    match self.contact_for(cl[i], u[i], fh) {
                        Some((cc, n)) => Contact { cc, n, f: fh, flag: 0 },
                        None => bad,
                    },
                );
                fcor = sub(fh, f0);
                dprev = 0.0;
                continue;
            }
            if held.get(i).copied().unwrap_or(false) {
                out.put(
                    i,
                    match self.contact_for(cl[i], u[i], f0) {
                        Some((cc, n)) => Contact { cc, n, f: f0, flag: 0 },
                        None => bad,
                    },
                );
                fcor = [0.0; 3];
                dprev = 0.0;
                floor = i + 1;
                continue;
            }
            (j1, j0, ja) = (j1.max(floor), j0.max(floor), ja.max(floor));
            let (cc0, n0) = match self.contact_for(cl[i], u[i], f0) {
                Some(x) => x,
                None => {
                    out.put(i, bad);
                    fcor = [0.0; 3];
                    dprev = 0.0;
                    continue;
                }
            };
            let c0 = Contact { cc: cc0, n: n0, f: f0, flag: 0 };
            while j1 + 1 < i && s[i] - s[j1 + 1] >= self.min_chord {
                j1 += 1;
            }
            if s[i] - s[j1] < self.min_chord {
                // No vertex `min_chord` behind and no feed given in `head` (the
                // first vertices of the backward pass or of a chunk's warm-up,
                // or where the backward pass failed). Over a chord h ≪ min_chord
                // the fixed point is ill-posed: a feed error δ slides C_C along
                // the path by ~r·δ, the chord follows f, and spurious solutions
                // appear or none (freeform_5axis, from rest with 0.6 µm steps:
                // vertices 1–2 did not converge and kept the (1.10) contact, 1°
                // off in tilt there — an 87 µm spike of the C_C polyline along
                // the path, which the brute-force ε_C found closer than the true
                // match). Keep the (1.10) feed turned by the last correction,
                // which varies over 0.1 mm by ~r·sinθt·Δκ.
                let f = match unit(add(f0, fcor), 1e-12) {
                    Some(v) if dot(v, f0) > 0.1 => v,
                    _ => f0,
                };
                out.put(
                    i,
                    match self.contact_for(cl[i], u[i], f) {
                        Some((cc, n)) => Contact { cc, n, f, flag: 0 },
                        None => Contact { flag: 2, ..c0 },
                    },
                );
                continue;
            }
            while j0 + 1 < j1 && s[j1] - s[j0 + 1] >= self.min_chord {
                j0 += 1;
            }
            while ja + 1 < j0 && s[j0] - s[ja + 1] >= self.min_chord {
                ja += 1;
            }
            let p0 = if j0 < j1 && s[j1] - s[j0] >= self.min_chord { Some(out.cc(j0)) } else { None };
            // the cubic only where the vertices are sparser than consecutive ones
            let pa = if p0.is_some() && j1 + 1 < i && ja < j0 && s[j0] - s[ja] >= self.min_chord {
                Some(out.cc(ja))
            } else {
                None
            };
            let (p1, f1) = (out.cc(j1), out.f(j1));
            let t0 = match unit(cross(f0, n0), 1e-12) {
                Some(t) => t,
                None => {
                    out.put(i, Contact { flag: 2, ..c0 });
                    fcor = [0.0; 3];
                    dprev = 0.0;
                    continue;
                }
            };
            let w0 = cross(t0, f0);
            // start from the (1.10) value turned by the previous vertex's correction
            let a_carry = match unit(add(f0, fcor), 1e-12) {
                Some(v) if dot(v, f0) > 0.1 => dot(v, w0) / dot(v, f0),
                _ => 0.0,
            };
            let a0 = if solved_run >= 4 { extrapolate(&sol_hist, s[i], a_carry) } else { a_carry };
            // the start's error varies slowly along the path: a second start
            // corrected by the previous vertex's (see `Plane::secant`)
            let a_alt = if dprev != 0.0 { Some(a0 + dprev) } else { None };
            let step = s[i] - s[j1];
            let pl = Plane { e: self, f0, w0, u: u[i] };
            let bt = BackTangent::new(p0, p1, Some(f1), 1e-12);
            // The tangents take the contact point as its offset d from C_L, the
            // last chord as (C_L − p1) + d: formed as cl + d first, the chord
            // would carry the rounding of the coordinates (3e5 mm at the end of
            // the bench path: ~1e-10 rad of noise in G, above the tolerance,
            // the secant then took up to 7 evaluations).
            let base = sub(cl[i], p1);
            let parabola = |d: V3| bt.chord_dir(add(base, d));
            // The parabola over chords of `min_chord` is robust (G1 corners at
            // stops included) but second order: on a smooth dense path its
            // tangent is off by ~1e-4 rad (C_C moved along the path by ~1 µm).
            // The cubic is third order but at corners has spurious solutions:
            // it is kept only when within CUBIC_TOL of the parabola's solution.
            let sol = match (pa, p0) {
                (Some(pa), Some(p0)) => {
                    let bt3 = BackTangent3::new(pa, p0, p1, 1e-12);
                    pl.cubic_or_parabola(a0, a_alt, &mut slope, step, |d| bt3.chord_dir(add(base, d)), parabola)
                }
                _ => {
                    let r = pl.solve(a0, a_alt, slope, step, &parabola);
                    if let Some(x) = r {
                        slope = x.slope;
                    }
                    r
                }
            };
            match sol {
                Some(x) => {
                    let c = Contact { cc: add(cl[i], x.d), n: x.n, f: pl.feed(x.a), flag: 0 };
                    fcor = sub(c.f, f0);
                    sol_hist = [(s[i], x.a), sol_hist[0], sol_hist[1], sol_hist[2]];
                    dprev = x.a - a0;
                    run = solved_run + 1;
                    out.put(i, c);
                }
                // keep the last correction: the next vertex starts where this one should have
                None => {
                    out.put(i, Contact { flag: 2, ..c0 });
                    dprev = 0.0;
                }
            }
        }
    }
}

/// Start of the fixed point of the vertex at arc length `x` from the solutions
/// (s, a) of the previous four (latest first, consecutive vertices): their cubic
/// extrapolation. The carried correction `a_carry` alone is first order in the
/// sample spacing h (on the bench path, 0.3 mm: G ≈ 3e-3 rad at the start, four
/// evaluations per vertex); the cubic is fourth order (G ≈ 3e-6, three). Only on
/// near-uniform spacing (the weights stay ≤ 6) and when it stays close to the
/// carried value (corners, stops: `a_carry`).
#[inline(always)]
fn extrapolate(h: &[(f64, f64); 4], x: f64, a_carry: f64) -> f64 {
    let d = [x - h[0].0, h[0].0 - h[1].0, h[1].0 - h[2].0, h[2].0 - h[3].0];
    let (lo, hi) = (d[0].min(d[1]).min(d[2]).min(d[3]), d[0].max(d[1]).max(d[2]).max(d[3]));
    if !(lo > 0.0 && hi <= 1.5 * lo) {
        return a_carry;
    }
    // Newton's divided differences on the nodes s1 > s2 > s3 > s4
    let ((s1, a1), (s2, a2), (s3, a3), (s4, a4)) = (h[0], h[1], h[2], h[3]);
    let (c1, c2, c3) = ((a1 - a2) / d[1], (a2 - a3) / d[2], (a3 - a4) / d[3]);
    let (q1, q2) = ((c1 - c2) / (s1 - s3), (c2 - c3) / (s2 - s4));
    let q = (q1 - q2) / (s1 - s4);
    let e = a1 + (x - s1) * (c1 + (x - s2) * (q1 + (x - s3) * q));
    if (e - a_carry).abs() <= 1e-2 {
        e
    } else {
        a_carry
    }
}

/// A solution of the fixed point of one vertex: a, the C_C offset from C_L
/// (1.9) and n of f(a), and the last secant slope dG/da (the next vertex's
/// first step).
#[derive(Clone, Copy)]
struct Sol {
    a: f64,
    d: V3,
    n: V3,
    slope: f64,
}

/// The fixed point of one vertex (tool axis `u`) in the plane (f0, w0) of its
/// (1.10) feed: f(a) = (f0 + a w0)/‖·‖, a = tan of the in-plane angle (no
/// trigonometry).
struct Plane<'e> {
    e: &'e Estim,
    f0: V3,
    w0: V3,
    u: V3,
}

impl Plane<'_> {
    #[inline(always)]
    fn feed(&self, a: f64) -> V3 {
        scale(axpy(self.f0, a, self.w0), 1.0 / (1.0 + a * a).sqrt())
    }

    /// G from the tangent `g` (any positive multiple) of the C_C path at f(a):
    /// the angle of the tangent in the plane − a. A tangent pointing backwards
    /// (C_C behind the previous point: g·f0 < 1e-3 for the unit tangent) is
    /// flagged as a jump (G ≈ 1e3).
    #[inline(always)]
    fn g_of(&self, a: f64, g: V3) -> f64 {
        let gf = dot(g, self.f0);
        let ga = if gf > 0.0 && gf * gf > 1e-6 * dot(g, g) { dot(g, self.w0) / gf } else { a + 1e3 };
        ga - a
    }

    /// G(a) with the C_C offset d = C_C − C_L and n of f(a); f itself is built
    /// once, for the result. `tangent` takes d.
    #[inline(always)]
    fn eval(&self, a: f64, tangent: &impl Fn(V3) -> Option<V3>) -> Option<(f64, V3, V3)> {
        let (f0, w0, u) = (self.f0, self.w0, self.u);
        // θn = 0: (1.17) from the unnormalised feed F, n ∝ |F|²u − (u·F)F
        // (|F|² = 1 + a², f0 ⊥ w0 unit): no square root before n, and one
        // division (the normalisation) on the evaluation's critical path
        let n = if self.e.pose.yaw_free() {
            let big = axpy(f0, a, w0);
            let q = 1.0 + a * a;
            unit(axpy(scale(u, q), -dot(u, big), big), 1e-12 * q)?
        } else {
            self.e.pose.normal(u, self.feed(a))?
        };
        let d = self.e.tool.cc_offset(u, n)?;
        Some((self.g_of(a, tangent(d)?), d, n))
    }

    /// The cubic tangent's solution where it lies within CUBIC_TOL of the
    /// parabola's, else the parabola's (see `Estim::pass`); `slope` carries the
    /// last secant slope from vertex to vertex.
    ///
    /// The cubic is solved first, from `a0`; the parabola's solution near it
    /// comes from one secant step on the parabola's G from the cubic's (G at the
    /// cubic's C_C needs no new contact point): its error, of the order of the
    /// product of the two residuals, is far below CUBIC_TOL. Only when that
    /// estimate is not clearly within CUBIC_TOL (or anything fails) are both
    /// solved in full as they were before: the parabola from `a0`, then the
    /// cubic from the parabola's solution.
    #[inline(always)]
    fn cubic_or_parabola(
        &self,
        a0: f64,
        a_alt: Option<f64>,
        slope: &mut f64,
        step: f64,
        cubic: impl Fn(V3) -> Option<V3>,
        parabola: impl Fn(V3) -> Option<V3>,
    ) -> Option<Sol> {
        let tol = FP_TOL / self.e.lever;
        if let Some(c3) = self.solve(a0, a_alt, *slope, step, &cubic) {
            if let Some(g0) = parabola(c3.d).map(|g| self.g_of(c3.a, g)) {
                let ap = if g0.abs() <= tol {
                    Some(c3.a)
                } else {
                    let sl = if (0.05..=20.0).contains(&c3.slope.abs()) { c3.slope } else { -1.0 };
                    let a1 = c3.a + (-g0 / sl).clamp(-0.2, 0.2);
                    match self.eval(a1, &parabola) {
                        Some((g1, _, _)) if g1.abs() < 0.5 * g0.abs() => Some(a1 - g1 * (a1 - c3.a) / (g1 - g0)),
                        _ => None,
                    }
                };
                if let Some(ap) = ap {
                    if norm(sub(self.feed(c3.a), self.feed(ap))) < 0.99 * CUBIC_TOL {
                        *slope = c3.slope;
                        return Some(c3);
                    }
                }
            }
        }
        let cp = self.solve(a0, a_alt, *slope, step, &parabola)?;
        *slope = cp.slope;
        let fp = self.feed(cp.a);
        match self.solve(dot(fp, self.w0) / dot(fp, self.f0), None, cp.slope, step, &cubic) {
            Some(c3) if norm(sub(self.feed(c3.a), fp)) < CUBIC_TOL => Some(c3),
            _ => Some(cp),
        }
    }

    /// Fixed point f → n (1.16) → C_C (1.9) → f = dC_C/ds in the plane (f0, w0),
    /// solved for G(a) = angle of the new tangent − a = 0 by the secant method
    /// (a plain iteration contracts slowly when the first steps move C_C by more
    /// than the sample spacing: the contact point then slides on the tool
    /// sphere, off the tangent line), its first step along `slope`, the dG/da of
    /// the previous vertex, or from a second start `a_alt`. `tangent` returns
    /// any positive multiple of the tangent. `None` when it does not converge
    /// or leaves the admissible feed directions.
    #[inline(always)]
    fn solve(
        &self,
        a_start: f64,
        a_alt: Option<f64>,
        slope: f64,
        step: f64,
        tangent: &impl Fn(V3) -> Option<V3>,
    ) -> Option<Sol> {
        let lever = self.e.lever;
        let tol = FP_TOL / lever; // rad
        let eval = |a: f64| self.eval(a, tangent);
        if let Some(x) = Self::secant(&eval, a_start, a_alt, slope, tol) {
            return Some(x);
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
                Some((g, _, _)) if g.abs() < 1.0 => {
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
            let (g, d, n) = eval(a)?;
            if g.abs() <= tol || (a1 - a0).abs() < 1e-15 {
                return Some(Sol { a, d, n, slope });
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

    /// Secant iteration on G from `a_start`, first step along `slope` (the
    /// previous vertex's dG/da; −1 is a plain fixed-point step); `None` when it
    /// does not converge, else a, the C_C offset and n there, and the last secant slope.
    ///
    /// With a second start `a_alt` both starts are evaluated first and the
    /// secant goes through them. The two evaluations are independent, so they
    /// overlap in the processor, where the step along `slope` waits for G at
    /// `a_start`: on a smooth path (`a_alt` the start corrected by the previous
    /// vertex's error) the secant through two close starts lands within the
    /// tolerance at once, two rounds of evaluations per vertex instead of three
    /// (the loop is bound by the latency of this chain from vertex to vertex).
    /// The step along `slope` is kept where `a_alt` is not usable.
    #[inline(always)]
    fn secant(
        eval: &impl Fn(f64) -> Option<(f64, V3, V3)>,
        a_start: f64,
        a_alt: Option<f64>,
        slope: f64,
        tol: f64,
    ) -> Option<Sol> {
        let e0 = eval(a_start);
        let alt = a_alt.filter(|&b| b != a_start).map(|b| (b, eval(b)));
        let (mut a0, (mut g0, d0, n0)) = (a_start, e0?);
        if g0.abs() <= tol {
            return Some(Sol { a: a0, d: d0, n: n0, slope });
        }
        if g0.abs() > 1.0 {
            return None; // the start itself is behind the previous contact point
        }
        let two_starts = match alt {
            Some((b, Some((gb, db, nb)))) => {
                if gb.abs() <= tol {
                    return Some(Sol { a: b, d: db, n: nb, slope });
                }
                let sl = (gb - g0) / (b - a0);
                (gb.abs() <= 1.0 && sl.is_finite() && (0.05..=20.0).contains(&sl.abs())).then_some((b, gb, db, nb))
            }
            _ => None,
        };
        let (mut a1, mut g1, mut d1, mut n1);
        if let Some((b, gb, db, nb)) = two_starts {
            // the better start is the one the secant keeps
            if gb.abs() <= g0.abs() {
                (a1, g1, d1, n1) = (b, gb, db, nb);
            } else {
                (a1, g1, d1, n1) = (a0, g0, d0, n0);
                (a0, g0) = (b, gb);
            }
        } else {
            let slope = if slope.is_finite() && (0.05..=20.0).contains(&slope.abs()) { slope } else { -1.0 };
            a1 = a0 + (-g0 / slope).clamp(-0.2, 0.2);
            (g1, d1, n1) = eval(a1)?;
            let mut tries = 0;
            while g1.abs() > 1.0 && tries < 20 {
                a1 = 0.5 * (a0 + a1);
                (g1, d1, n1) = eval(a1)?;
                tries += 1;
            }
        }
        for _ in 0..FP_MAX_ITER {
            let den = g1 - g0;
            if g1.abs() <= tol {
                let sl = den / (a1 - a0);
                return Some(Sol { a: a1, d: d1, n: n1, slope: if sl.is_finite() { sl } else { slope } });
            }
            if den == 0.0 || !den.is_finite() {
                return None;
            }
            let step = (-g1 * (a1 - a0) / den).clamp(-0.2, 0.2);
            a0 = a1;
            g0 = g1;
            a1 += step;
            (g1, d1, n1) = eval(a1)?;
            // C_C pushed behind the previous contact point reverses the tangent:
            // G jumps by about π. Back off towards the last good iterate.
            let mut tries = 0;
            while g1.abs() > 1.0 && tries < 20 {
                a1 = 0.5 * (a0 + a1);
                (g1, d1, n1) = eval(a1)?;
                tries += 1;
            }
        }
        None
    }
}
