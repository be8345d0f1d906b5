//! The reference path of the stage: its polylines (C_L, C_C), the estimated
//! contact points, normals and feeds per vertex, built once and shared
//! read-only by the metric and the searches.

use rayon::prelude::*;

use super::cutter_bound::{ball_segments, BallSegment};
use super::estimator::{Estim, Estimator, Sink, NAN3};
use super::polyline::Polyline;
use super::tangent::{tangent_back, tangent_fwd};
use super::ContourOptions;
use crate::errors::{OgaError, Result};
use crate::memory;
use crate::tool::{cross, dot, norm, scale, sub, Tool, ToolPose, V3};

/// A reference path with its estimated contact points and normals, built once
/// and shared read-only by the metric and the searches.
#[derive(Debug, Clone)]
pub struct ContourReference {
    pub(super) tool: Tool,
    pub(super) pose: ToolPose,
    pub(super) opts: ContourOptions,
    pub(super) est: Estim,
    // per polyline vertex
    /// C_L per vertex while the reference is built (then moved into `cl_line`).
    pub(super) cl: Vec<V3>,
    pub(super) u: Vec<V3>,
    pub(super) f_cl: Vec<V3>,
    /// C_C per vertex while the reference is built (then moved into `cc_line`).
    pub(super) cc: Vec<V3>,
    pub(super) n: Vec<V3>,
    pub(super) f: Vec<V3>,
    pub(super) flags: Vec<u8>,
    /// Cumulative C_L arc length per vertex (mm).
    pub(super) s_cl: Vec<f64>,
    // the polylines as the trackers read them (`polyline`); they own the
    // vertices (C_C and C_L) once the reference is built
    pub(super) cc_line: Polyline,
    pub(super) cl_line: Polyline,
    // per sample
    pub(super) vertex_of_sample: Vec<u32>,
    pub(super) first_sample_of_vertex: Vec<u32>,
    /// C_L of each sample (e_t of (1.5)); empty when every sample is its own
    /// vertex: then it is `cl_line`'s vertices (see `cl_of_sample`).
    pub(super) cl_sample: Vec<V3>,
    /// Per sample: does the reference cut there (its motion is "feed")?
    /// Empty: every sample cuts. See `cutter_bound`.
    pub(super) cutting: Vec<bool>,
    /// Per vertex: its feed was held from a neighbour, because it does not cut
    /// (`hold_feed_off_cut`) or ran along the tool axis (`hold_feed_along_axis`),
    /// or it is a corner (`mark_corners`); empty when none is. The exact
    /// estimator takes their (1.10) contacts and restarts after them.
    pub(super) feed_held: Vec<bool>,
    /// The reference ball-centre polyline of `cutter_bound` (ball tools).
    pub(super) ball_segments: Vec<BallSegment>,
}

/// Row `k` of an (N, 6) [x, y, z, i, j, k] array as (C_L, unit u), validated.
pub(super) fn read_pose(name: &str, rows: &[f64], k: usize) -> Result<(V3, V3)> {
    let r = &rows[6 * k..6 * k + 6];
    if let Some(j) = r.iter().position(|v| !v.is_finite()) {
        return Err(OgaError::input_at(name, k, format!("non-finite value in column {j}")));
    }
    let l = norm([r[3], r[4], r[5]]);
    if (l - 1.0).abs() > 1e-3 {
        return Err(OgaError::input_at(
            name,
            k,
            format!("tool axis (columns 3..6) must be a unit vector, its norm is {l}"),
        ));
    }
    Ok(pose_of(rows, k))
}

/// Row `k` as (C_L, unit u), not validated (`read_pose` once checked it).
#[inline(always)]
pub(super) fn pose_of(rows: &[f64], k: usize) -> (V3, V3) {
    let r = &rows[6 * k..6 * k + 6];
    let u = [r[3], r[4], r[5]];
    ([r[0], r[1], r[2]], scale(u, 1.0 / norm(u)))
}

pub(super) fn check_rows(name: &str, rows: &[f64]) -> Result<usize> {
    if rows.len() % 6 != 0 {
        return Err(OgaError::input(name, "must have 6 columns [x, y, z, i, j, k]"));
    }
    Ok(rows.len() / 6)
}

/// Feeds around the samples that do not cut. A vertex without a cutting
/// sample takes the last cutting vertex's feed (the first one's, before it).
/// A cut that starts after such a run starts as the path does at vertex 0:
/// its first vertex takes the forward tangent of the next C_L vertices, its
/// second the tangent through the first (the (1.10) parabola through the
/// last three vertices would run along the re-approach, parallel to the tool
/// axis). A vertex's samples are
/// `first_sample_of_vertex[v]..first_sample_of_vertex[v + 1]`.
/// Returns which vertices do not cut (their feeds were held); empty when all cut.
fn hold_feed_off_cut(f_cl: &mut [V3], cl: &[V3], first_sample_of_vertex: &[u32], cutting: &[bool]) -> Vec<bool> {
    let nv = f_cl.len();
    let cuts: Vec<bool> = (0..nv)
        .map(|v| {
            let a = first_sample_of_vertex[v] as usize;
            let b = first_sample_of_vertex.get(v + 1).map_or(cutting.len(), |&x| x as usize);
            cutting[a..b].iter().any(|&c| c)
        })
        .collect();
    for v in 1..nv {
        if cuts[v] && !cuts[v - 1] {
            if let Some(f) = tangent_fwd(cl[v], cl[(v + 1).min(nv - 1)], cl.get(v + 2).copied(), 0.0) {
                f_cl[v] = f;
            }
            if v + 1 < nv && cuts[v + 1] {
                if let Some(f) = tangent_back(None, cl[v], cl[v + 1], Some(f_cl[v]), 0.0) {
                    f_cl[v + 1] = f;
                }
            }
        }
    }
    let Some(first) = cuts.iter().position(|&c| c) else { return Vec::new() };
    let mut held = f_cl[first];
    for v in 0..nv {
        if cuts[v] {
            held = f_cl[v];
        } else {
            f_cl[v] = held;
        }
    }
    if cuts.iter().all(|&c| c) {
        return Vec::new();
    }
    cuts.iter().map(|&c| !c).collect()
}

/// Below this sine of the angle between the feed and the tool axis the feed
/// runs along the axis (a plunge or a retract along u): the contact normal of
/// (1.16), the component of u across f, is then rounding, and the contact
/// point would jump around the tool from one sample to the next.
const AXIAL_FEED_SIN: f64 = 1e-6;

/// Feeds that run along the tool axis (see `AXIAL_FEED_SIN`). Such a vertex
/// takes the feed of the last vertex before it that has a usable one (the
/// first usable one's, before it), so that its contact point stays where it
/// was on the tool while C_L moves along u: the estimate stays continuous
/// through plunges and retracts, which every CAM program has at its
/// approaches. Marks the vertices it changed in `held` (empty: none yet; it
/// stays empty when no vertex is changed); with no usable feed at all nothing
/// is changed (the estimate then fails and says why).
fn hold_feed_along_axis(f_cl: &mut [V3], u: &[V3], held: &mut Vec<bool>) {
    let axial = |f: V3, u: V3| norm(cross(f, u)) < AXIAL_FEED_SIN;
    if !f_cl.par_iter().zip(u.par_iter()).any(|(&f, &uv)| axial(f, uv)) {
        return;
    }
    let Some(first) = (0..f_cl.len()).find(|&v| !axial(f_cl[v], u[v])) else { return };
    let mut held_feed = f_cl[first];
    if held.is_empty() {
        *held = vec![false; f_cl.len()];
    }
    for v in 0..f_cl.len() {
        if axial(f_cl[v], u[v]) {
            f_cl[v] = held_feed;
            held[v] = true;
        } else {
            held_feed = f_cl[v];
        }
    }
}

/// Above this turn of the (1.10) feed from one vertex to the next the path has
/// a corner (a G1 corner at an exact stop; a smooth path sampled at the
/// position-loop period turns by a fraction of a degree): the contact point
/// jumps around the tool there, and a tangent of the C_C path through the
/// jump is meaningless (seen: ε_C off by 3.2 µm for 4.3 mm after a 45° corner).
const CORNER_TURN_COS: f64 = 0.866_025_403_784_438_6; // cos 30°

/// Marks in `restart` the vertices whose feed turns by more than 30° from the
/// previous vertex's (`CORNER_TURN_COS`); `restart` stays empty when none does.
fn mark_corners(f_cl: &[V3], restart: &mut Vec<bool>) {
    let corner = |v: usize| v > 0 && dot(f_cl[v - 1], f_cl[v]) < CORNER_TURN_COS;
    if !(0..f_cl.len()).into_par_iter().any(corner) {
        return;
    }
    if restart.is_empty() {
        *restart = vec![false; f_cl.len()];
    }
    for (v, r) in restart.iter_mut().enumerate() {
        *r |= corner(v);
    }
}

/// `held[start..end]`, or empty when no feed was held.
fn held_in(held: &[bool], start: usize, end: usize) -> &[bool] {
    if held.is_empty() {
        held
    } else {
        &held[start..end]
    }
}

impl ContourReference {
    /// Builds the reference from `ref_clu`, row-major (N, 6) [x, y, z, i, j, k].
    pub fn new(
        ref_clu: &[f64],
        tool: Tool,
        tilt_deg: f64,
        yaw_deg: f64,
        opts: ContourOptions,
    ) -> Result<ContourReference> {
        Self::build(ref_clu, tool, tilt_deg, yaw_deg, opts, None, None)
    }

    /// [`ContourReference::new`] with the samples that cut (one per sample;
    /// false for rapids and retracts, see `cutter_bound`). A vertex with no
    /// cutting sample takes the feed direction of the last cutting vertex
    /// before it (the first after it, for a leading run) in the contact
    /// estimate: a retract moves C_L along the tool axis, where (1.9) has no
    /// normal, and the contact point of a sample that does not cut only has
    /// to stay defined and continuous, not to be a contact.
    pub fn with_cutting(
        ref_clu: &[f64],
        tool: Tool,
        tilt_deg: f64,
        yaw_deg: f64,
        opts: ContourOptions,
        cutting: Vec<bool>,
    ) -> Result<ContourReference> {
        Self::build(ref_clu, tool, tilt_deg, yaw_deg, opts, None, Some(cutting))
    }

    /// The reference with the contact points given instead of estimated: the
    /// oracle comparisons feed both engines the same contacts, so that the
    /// matching and the errors are compared bit for bit independently of the
    /// changes of the estimator (`oracle::tests`).
    #[cfg(test)]
    pub(crate) fn with_contacts(
        ref_clu: &[f64],
        tool: Tool,
        tilt_deg: f64,
        yaw_deg: f64,
        opts: ContourOptions,
        given: GivenContacts<'_>,
    ) -> Result<ContourReference> {
        Self::build(ref_clu, tool, tilt_deg, yaw_deg, opts, Some(given), None)
    }

    fn build(
        ref_clu: &[f64],
        tool: Tool,
        tilt_deg: f64,
        yaw_deg: f64,
        opts: ContourOptions,
        given: Option<GivenContacts<'_>>,
        cutting: Option<Vec<bool>>,
    ) -> Result<ContourReference> {
        let tool = tool.validated()?;
        let pose = ToolPose::from_degrees(tilt_deg, yaw_deg, &tool)?;
        opts.validate()?;
        let n_s = check_rows("ref_clu", ref_clu)?;
        if n_s < 2 {
            return Err(OgaError::input("ref_clu", format!("needs at least 2 samples, got {n_s}")));
        }
        let est = Estim::new(tool, pose, opts.estimator, opts.min_chord);
        // The rows, validated in parallel; an invalid row gets a NaN tool axis and
        // its error is raised by the sequential merge below when it reaches it, so
        // that the first error in sample order is the one reported.
        let mut cl_sample = memory::vec_with_capacity(n_s);
        let mut u = memory::vec_with_capacity(n_s);
        (0..n_s)
            .into_par_iter()
            .map(|k| read_pose("ref_clu", ref_clu, k).unwrap_or((NAN3, NAN3)))
            .unzip_into_vecs(&mut cl_sample, &mut u);
        // The C_L steps in parallel. Where every step is at least `min_step`
        // (and every row valid) each sample is its own vertex and the merge
        // below has nothing to do: the vertices are the samples, the C_L arc
        // length the running sum of the steps (summed in the merge's order:
        // the same bits).
        let mut s_cl = memory::vec_with_capacity(n_s);
        (0..n_s)
            .into_par_iter()
            .with_min_len(4096)
            .map(|k| if k == 0 { 0.0 } else { norm(sub(cl_sample[k], cl_sample[k - 1])) })
            .collect_into_vec(&mut s_cl);
        let moving = u.par_iter().all(|v: &V3| !v[0].is_nan()) && s_cl[1..].par_iter().all(|&h| h >= opts.min_step);
        let (cl, vertex_of_sample, first_sample_of_vertex);
        if moving {
            let mut acc = 0.0;
            for h in s_cl.iter_mut() {
                acc += *h;
                *h = acc;
            }
            // the samples are the vertices: C_L kept once (`cl_of_sample`)
            let c = std::mem::take(&mut cl_sample);
            let (mut vs, mut fs) = (memory::vec_with_capacity(n_s), memory::vec_with_capacity(n_s));
            (0..n_s as u32).into_par_iter().collect_into_vec(&mut vs);
            (0..n_s as u32).into_par_iter().collect_into_vec(&mut fs);
            (cl, vertex_of_sample, first_sample_of_vertex) = (c, vs, fs);
        } else {
            // Standstill merge (sequential: a sample is compared with the last kept
            // vertex). The tool axes are compacted in place (a vertex's sample is at
            // or after its index); the C_L arc length accumulates the kept steps.
            let mut c = memory::vec_with_capacity(n_s);
            s_cl = memory::vec_with_capacity(n_s);
            let mut vs = memory::vec_with_capacity(n_s);
            let mut fs = memory::vec_with_capacity(n_s);
            let mut acc = 0.0;
            for k in 0..n_s {
                let (p, uk) = (cl_sample[k], u[k]);
                if uk[0].is_nan() {
                    read_pose("ref_clu", ref_clu, k)?;
                }
                if let Some(&last) = c.last() {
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
                        vs.push((c.len() - 1) as u32);
                        continue;
                    }
                    acc += step;
                }
                u[c.len()] = uk;
                vs.push(c.len() as u32);
                fs.push(k as u32);
                s_cl.push(acc);
                c.push(p);
            }
            (cl, vertex_of_sample, first_sample_of_vertex) = (c, vs, fs);
        }
        let nv = cl.len();
        u.truncate(nv);
        if nv < 2 {
            return Err(OgaError::input("ref_clu", "the reference does not move (fewer than 2 distinct C_L points)"));
        }
        // (1.10) feed of the C_L path, used for the flank plane (1.23). From
        // vertex 2 on it is the parabola through the last three vertices, whose
        // chords are ≥ min_step > 0: the arc rule (the only use of the previous
        // feed) never applies there, so the feeds are independent (parallel).
        let f_first = tangent_fwd(cl[0], cl[1], cl.get(2).copied(), 0.0).unwrap();
        let mut f_cl = memory::vec_with_capacity(nv);
        (0..nv)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| match i {
                0 => f_first,
                1 => tangent_back(None, cl[0], cl[1], Some(f_first), 0.0).unwrap(),
                _ => tangent_back(Some(cl[i - 2]), cl[i - 1], cl[i], None, 0.0).unwrap(),
            })
            .collect_into_vec(&mut f_cl);
        let mut feed_held = Vec::new();
        if let Some(c) = &cutting {
            if c.len() != n_s {
                return Err(OgaError::input(
                    "cutting",
                    format!("has {} values for {} reference samples", c.len(), n_s),
                ));
            }
            feed_held = hold_feed_off_cut(&mut f_cl, &cl, &first_sample_of_vertex, c);
        }
        hold_feed_along_axis(&mut f_cl, &u, &mut feed_held);
        mark_corners(&f_cl, &mut feed_held);
        let mut r = ContourReference {
            tool,
            pose,
            opts,
            est,
            cl,
            u,
            f_cl,
            cc: Vec::new(),
            n: Vec::new(),
            f: Vec::new(),
            flags: Vec::new(),
            s_cl,
            cc_line: Polyline::default(),
            cl_line: Polyline::default(),
            vertex_of_sample,
            first_sample_of_vertex,
            cl_sample,
            cutting: Vec::new(),
            feed_held,
            ball_segments: Vec::new(),
        };
        if let Some(g) = given {
            assert!(
                g.cc.len() == nv && g.n.len() == nv && g.f.len() == nv && g.flags.len() == nv,
                "given contacts: one per vertex"
            );
            r.est.estimator = g.estimator;
            r.opts.estimator = g.estimator;
            (r.cc, r.n, r.f, r.flags) = (g.cc.to_vec(), g.n.to_vec(), g.f.to_vec(), g.flags.to_vec());
        } else {
            r.estimate_contacts(tilt_deg, yaw_deg)?;
        }
        if given.is_none() && r.est.estimator == Estimator::Exact && tool.needs_v() && r.n_not_converged() > 0 {
            // With a flat part the contact point moves by (R − r)/sin θt per radian
            // of feed error and the fixed point can be ill-posed (the tangent
            // through C_C(f) follows f). Mixing estimators along one path would be
            // worse than either: the whole path uses (1.10). See `estimator()`.
            r.est.estimator = Estimator::Thesis;
            r.opts.estimator = Estimator::Thesis;
            r.estimate_contacts(tilt_deg, yaw_deg)?;
        }
        r.ball_segments = ball_segments(tool, &r.cl, &r.u);
        let (cc, cl) = (std::mem::take(&mut r.cc), std::mem::take(&mut r.cl));
        (r.cc_line, r.cl_line) = rayon::join(|| Polyline::new(cc), || Polyline::new(cl));
        if let Some(c) = cutting {
            r.set_cutting(c)?;
        }
        Ok(r)
    }

    /// Reference contact points, causally vertex by vertex (`Estim::pass`). The
    /// feed at vertex 0 has no history: for (1.10) it is the forward tangent of
    /// the C_L path; for the exact estimator it comes from a backward pass over
    /// the first vertices (the reversed path with the tilt negated — the same
    /// tool axes — from the first vertex m ≥ 64 at ≥ 64·`min_chord` of arc
    /// length, or N−1, down to 0), so that the start-up transient of the causal
    /// estimate decays before vertex 0 instead of after it. The vertices within
    /// `min_chord` of vertex 0 take their feeds from that pass too (it reaches
    /// them with chords of at least `min_chord`).
    fn estimate_contacts(&mut self, tilt_deg: f64, yaw_deg: f64) -> Result<()> {
        let nv = self.cl.len();
        let e = self.est;
        let (mut cc, mut n, mut f, mut flags) =
            (memory::zeroed(nv), memory::zeroed(nv), memory::zeroed(nv), vec![0u8; nv]);
        if e.estimator == Estimator::Thesis {
            e.contacts_1_10(
                &self.cl,
                &self.u,
                &self.f_cl,
                Sink {
                    skip: 0,
                    warm_cc: &mut [],
                    warm_f: &mut [],
                    cc: &mut cc,
                    n: &mut n,
                    f: &mut f,
                    flags: &mut flags,
                },
            );
        } else {
            self.exact_contacts(
                tilt_deg,
                yaw_deg,
                Sink {
                    skip: 0,
                    warm_cc: &mut [],
                    warm_f: &mut [],
                    cc: &mut cc,
                    n: &mut n,
                    f: &mut f,
                    flags: &mut flags,
                },
            )?;
        }
        if let Some(i) = cc.par_iter().position_first(|c| !c.iter().all(|v| v.is_finite())) {
            return Err(OgaError::input_at(
                "ref_clu",
                self.first_sample_of_vertex[i] as usize,
                "cannot estimate the contact point: no normal (tool axis parallel to the feed, or u = n for a tool with a flat part)",
            ));
        }
        (self.cc, self.n, self.f, self.flags) = (cc, n, f, flags);
        Ok(())
    }

    /// The exact estimator's contacts of all the vertices into `out`: the
    /// backward pass for the first feeds (see `estimate_contacts`), then the
    /// causal pass.
    fn exact_contacts(&self, tilt_deg: f64, yaw_deg: f64, out: Sink<'_>) -> Result<()> {
        let nv = self.cl.len();
        let e = self.est;
        let (cl, u, f_cl, s) = (&self.cl, &self.u, &self.f_cl, &self.s_cl);
        // feeds of the first vertices: vertex 0's, and those of the vertices
        // without a chord of `min_chord` behind them (see `Estim::pass`)
        let mut head = vec![f_cl[0]];
        // arc length over which a cold start's transient is left to decay: 64
        // vertices, and at least 64 chords of the exact estimator
        let decay = 64.0 * e.min_chord;
        {
            let rev = Estim::new(
                self.tool,
                ToolPose::from_degrees(-tilt_deg, yaw_deg, &self.tool)?,
                e.estimator,
                e.min_chord,
            );
            let mut m = (nv - 1).min(64);
            while m + 1 < nv && s[m] < decay {
                m += 1;
            }
            let rcl: Vec<V3> = (0..=m).rev().map(|i| cl[i]).collect();
            let ru: Vec<V3> = (0..=m).rev().map(|i| u[i]).collect();
            let mut rf: Vec<V3> = Vec::with_capacity(m + 1);
            rf.push(scale(f_cl[m], -1.0));
            for t in 1..=m {
                let p0 = if t >= 2 { Some(rcl[t - 2]) } else { None };
                let prev = rf[t - 1];
                rf.push(tangent_back(p0, rcl[t - 1], rcl[t], Some(prev), 0.0).unwrap_or(prev));
            }
            // arc length along the reversed run, accumulated in its own order
            let mut rs = Vec::with_capacity(m + 1);
            let mut acc = 0.0;
            for t in 0..=m {
                if t > 0 {
                    acc += norm(sub(rcl[t], rcl[t - 1]));
                }
                rs.push(acc);
            }
            let (mut bcc, mut bn, mut bf, mut bflags) =
                (vec![[0.0; 3]; m + 1], vec![[0.0; 3]; m + 1], vec![[0.0; 3]; m + 1], vec![0u8; m + 1]);
            let mut sink = Sink {
                skip: 0,
                warm_cc: &mut [],
                warm_f: &mut [],
                cc: &mut bcc,
                n: &mut bn,
                f: &mut bf,
                flags: &mut bflags,
            };
            rev.pass(&rcl, &ru, &rf, &rs, &rf[..1], &[], &mut sink);
            // The backward pass's contacts at the first vertices use chords of
            // at least `min_chord` on their far side, where the causal pass has
            // none: its feeds there, as long as it converged.
            for i in 0..=m {
                let (cf, flag) = (bf[m - i], bflags[m - i]);
                if (i > 0 && s[i] >= e.min_chord) || flag != 0 || !cf.iter().all(|v| v.is_finite()) {
                    break;
                }
                let f = scale(cf, -1.0);
                if i == 0 {
                    head[0] = f;
                } else {
                    head.push(f);
                }
            }
        }
        // Causal pass. Long paths run in chunks of CHUNK vertices in parallel;
        // each chunk after the first starts at least WARM vertices (and `decay`
        // mm) early from a cold (1.10) start whose transient has died out (by
        // orders of magnitude) when the chunk begins. Chunk bounds do not depend
        // on the thread count. Each chunk writes its own vertices' contacts in
        // place; its warm-up goes to scratch.
        const CHUNK: usize = 16384;
        const WARM: usize = 64;
        let size = if nv > 2 * CHUNK { CHUNK } else { nv };
        out.par_chunks(size).for_each(|(c, mut sink)| {
            let keep = c * size;
            let end = keep + sink.cc.len();
            if c == 0 {
                e.pass(
                    &cl[..end],
                    &u[..end],
                    &f_cl[..end],
                    &s[..end],
                    &head,
                    held_in(&self.feed_held, 0, end),
                    &mut sink,
                );
            } else {
                let mut start = keep - WARM;
                while start > 0 && s[keep] - s[start] < decay {
                    start -= 1;
                }
                let (mut wcc, mut wf) = (vec![[0.0; 3]; keep - start], vec![[0.0; 3]; keep - start]);
                let mut sink = Sink { skip: keep - start, warm_cc: &mut wcc, warm_f: &mut wf, ..sink };
                e.pass(
                    &cl[start..end],
                    &u[start..end],
                    &f_cl[start..end],
                    &s[start..end],
                    &f_cl[start..=start],
                    held_in(&self.feed_held, start, end),
                    &mut sink,
                );
            }
        });
        Ok(())
    }

    pub fn n_samples(&self) -> usize {
        self.vertex_of_sample.len()
    }
    pub fn n_vertices(&self) -> usize {
        self.cl_line.pts().len()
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
        self.cc_line.pts()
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
}

/// Contact points per vertex given to `ContourReference::with_contacts`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GivenContacts<'a> {
    pub estimator: Estimator,
    pub cc: &'a [V3],
    pub n: &'a [V3],
    pub f: &'a [V3],
    pub flags: &'a [u8],
}
