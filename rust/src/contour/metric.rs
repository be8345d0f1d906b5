//! Contour errors of an actual path (module docs of `contour`, "Contour
//! errors"): ε_C (1.18)–(1.21), ε_L (1.6), ε_u (1.8), e_t (1.5), flank ε_F
//! (1.22)–(1.26) per sample, the whole-path evaluation, and their summary
//! statistics ((3.4)).

use super::polyline::Match;
use super::reference::{check_rows, pose_of, read_pose};
use super::tangent::nlerp;
use super::{ActualState, ContourOptions, ContourReference};
use crate::errors::{OgaError, Result};
use crate::memory;
use crate::tool::{axpy, cross, dot, norm, sub, unit, Tool, V3};

/// All errors of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointErrors {
    /// Signed ε_C, mm (+ under-cut, − over-cut), (1.18)–(1.21).
    pub eps_c: f64,
    /// ε_L, mm (1.6).
    pub eps_l: f64,
    /// ε_u, degrees (1.8).
    pub eps_u: f64,
    /// e_t, mm (1.5).
    pub e_t: f64,
    /// Actual contact point, mm.
    pub cc: V3,
    /// Reference sample index of the start of the ε_C segment.
    pub segment: usize,
    /// Flank milling (1.24)–(1.26), mm (NaN without a flank height).
    pub eps_fl: f64,
    pub eps_fh: f64,
    pub eps_f: f64,
}

impl ContourReference {
    /// All errors of one actual sample (ε_C exactly as `step_cc` computes it).
    #[inline(always)]
    pub fn step(&self, st: &mut ActualState, cl: V3, u: V3) -> PointErrors {
        let k = st.k;
        let (ml, win) = self.match_l(st, cl);
        let (p, mc) = self.errors_after_l(k, &ml, win, cl, u);
        st.seg_c = mc.j as u32;
        st.lam_c = mc.lam;
        p
    }

    /// C_L of reference sample k (the last one beyond the end).
    #[inline(always)]
    fn cl_of_sample(&self, k: usize) -> V3 {
        let k = k.min(self.n_samples() - 1);
        if self.cl_sample.is_empty() {
            self.cl_line.pts()[k]
        } else {
            self.cl_sample[k]
        }
    }

    /// The errors of sample k given its ε_L match `ml` (all of `step` after
    /// `match_l`, which carries nothing to the next sample); also the ε_C match.
    #[inline(always)]
    fn errors_after_l(&self, k: usize, ml: &Match, win: (usize, usize), cl: V3, u: V3) -> (PointErrors, Match) {
        let (cc, mc) = self.match_c(ml, win, cl, u);
        let eps_c = self.signed(&mc);
        let (jl, lam, e, seg) = (ml.j, ml.lam, ml.e, mc.j);
        let ur = nlerp(self.u[jl], self.u[jl + 1], lam);
        let eps_u = dot(ur, u).clamp(-1.0, 1.0).acos().to_degrees();
        let e_t = norm(sub(self.cl_of_sample(k), cl));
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
        let p = PointErrors {
            eps_c,
            eps_l: ml.d2.sqrt(),
            eps_u,
            e_t,
            cc,
            segment: self.first_sample_of_vertex[seg] as usize,
            eps_fl,
            eps_fh,
            eps_f,
        };
        (p, mc)
    }

    /// Per-sample errors of a whole actual path (row-major (N, 6), N = the
    /// number of reference samples): bit for bit `step` from `initial_state(0)`
    /// over all samples, in two passes. The ε_L tracker is the only stage
    /// carried from sample to sample: pass 1 runs it, sequentially, keeping the
    /// segment of each match. The rest of a sample depends on that segment only
    /// (the match itself is recomputed from it: the tracker's match *is*
    /// `Polyline::match_on` of its segment): pass 2, in chunks of samples
    /// spawned as pass 1 finishes them, so that the other threads work while
    /// pass 1 goes on. Chunk bounds do not depend on the thread count.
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
        let flank = self.opts.flank_height.is_some();
        if rayon::current_num_threads() == 1 {
            // one pass (the same values: pass 2 only recomputes what pass 1
            // knew, ~15 % more work that only pays with a second thread)
            let mut st = self.initial_state(0);
            let mut out = ContourResult::with_capacity(n, flank);
            for k in 0..n {
                let (cl, u) = read_pose("act_clu", act_clu, k)?;
                out.push(&self.step(&mut st, cl, u));
            }
            return Ok(out);
        }
        const CHUNK: usize = 16384;
        // Chunks write their samples in place: no per-chunk buffers to fault
        // in and copy. A bad sample stops pass 1 with its error (the partial
        // result is dropped).
        let mut out = ContourResult::zeroed(n, flank);
        let mut bad = None;
        rayon::scope(|scope| {
            let mut st = self.initial_state(0);
            let mut rest = out.slots();
            for c in 0..n.div_ceil(CHUNK) {
                let k0 = c * CHUNK;
                let (mut mine, r) = rest.split_at(CHUNK.min(n - k0));
                rest = r;
                let mut segs: Vec<u32> = Vec::with_capacity(CHUNK);
                for k in k0..(k0 + CHUNK).min(n) {
                    match read_pose("act_clu", act_clu, k) {
                        Ok((cl, _)) => segs.push(self.match_l(&mut st, cl).0.j as u32),
                        Err(e) => {
                            bad = Some(e);
                            return;
                        }
                    }
                }
                scope.spawn(move |_| {
                    for (i, &j) in segs.iter().enumerate() {
                        let k = k0 + i;
                        let (cl, u) = pose_of(act_clu, k); // validated in pass 1
                        let ml = self.cl_line.match_on(j as usize, cl);
                        let (p, _) = self.errors_after_l(k, &ml, self.window(k), cl, u);
                        mine.put(i, &p);
                    }
                });
            }
        });
        match bad {
            Some(e) => Err(e),
            None => Ok(out),
        }
    }

    /// Runs the state through actual samples (history before a horizon).
    pub fn advance(&self, st: &mut ActualState, act_clu: &[f64]) -> Result<()> {
        let n = check_rows("history", act_clu)?;
        for k in 0..n {
            let (cl, u) = read_pose("history", act_clu, k)?;
            self.step(st, cl, u);
        }
        Ok(())
    }
}

/// Per-sample errors, column-wise.
#[derive(Debug, Clone, Default)]
pub struct ContourResult {
    pub eps_c: Vec<f64>,
    pub eps_l: Vec<f64>,
    pub eps_u: Vec<f64>,
    pub e_t: Vec<f64>,
    pub cc: Vec<V3>,
    pub segment: Vec<u32>,
    pub eps_fl: Vec<f64>,
    pub eps_fh: Vec<f64>,
    pub eps_f: Vec<f64>,
}

impl ContourResult {
    pub(super) fn with_capacity(n: usize, flank: bool) -> Self {
        let fl = if flank { n } else { 0 };
        ContourResult {
            eps_c: memory::vec_with_capacity(n),
            eps_l: memory::vec_with_capacity(n),
            eps_u: memory::vec_with_capacity(n),
            e_t: memory::vec_with_capacity(n),
            cc: memory::vec_with_capacity(n),
            segment: memory::vec_with_capacity(n),
            eps_fl: memory::vec_with_capacity(fl),
            eps_fh: memory::vec_with_capacity(fl),
            eps_f: memory::vec_with_capacity(fl),
        }
    }
    /// n samples of zeros, to be overwritten in place (`slots`). The zeros
    /// cost nothing up front: the arrays are fresh zero pages, faulted in by
    /// the writers.
    fn zeroed(n: usize, flank: bool) -> Self {
        let fl = if flank { n } else { 0 };
        ContourResult {
            eps_c: memory::zeroed(n),
            eps_l: memory::zeroed(n),
            eps_u: memory::zeroed(n),
            e_t: memory::zeroed(n),
            cc: memory::zeroed(n),
            segment: memory::zeroed(n),
            eps_fl: memory::zeroed(fl),
            eps_fh: memory::zeroed(fl),
            eps_f: memory::zeroed(fl),
        }
    }
    fn slots(&mut self) -> ResultSlots<'_> {
        ResultSlots {
            eps_c: &mut self.eps_c,
            eps_l: &mut self.eps_l,
            eps_u: &mut self.eps_u,
            e_t: &mut self.e_t,
            cc: &mut self.cc,
            segment: &mut self.segment,
            eps_fl: &mut self.eps_fl,
            eps_fh: &mut self.eps_fh,
            eps_f: &mut self.eps_f,
        }
    }
    pub(super) fn push(&mut self, p: &PointErrors) {
        self.eps_c.push(p.eps_c);
        self.eps_l.push(p.eps_l);
        self.eps_u.push(p.eps_u);
        self.e_t.push(p.e_t);
        self.cc.push(p.cc);
        self.segment.push(p.segment as u32);
        if self.eps_fl.capacity() > 0 {
            self.eps_fl.push(p.eps_fl);
            self.eps_fh.push(p.eps_fh);
            self.eps_f.push(p.eps_f);
        }
    }
}

/// The samples of a run of a `ContourResult`, written in place (the flank
/// columns are empty without a flank height).
struct ResultSlots<'a> {
    eps_c: &'a mut [f64],
    eps_l: &'a mut [f64],
    eps_u: &'a mut [f64],
    e_t: &'a mut [f64],
    cc: &'a mut [V3],
    segment: &'a mut [u32],
    eps_fl: &'a mut [f64],
    eps_fh: &'a mut [f64],
    eps_f: &'a mut [f64],
}

impl<'a> ResultSlots<'a> {
    /// The first m samples and the rest.
    fn split_at(self, m: usize) -> (ResultSlots<'a>, ResultSlots<'a>) {
        let f = self.eps_fl.len().min(m);
        let (eps_c, eps_c2) = self.eps_c.split_at_mut(m);
        let (eps_l, eps_l2) = self.eps_l.split_at_mut(m);
        let (eps_u, eps_u2) = self.eps_u.split_at_mut(m);
        let (e_t, e_t2) = self.e_t.split_at_mut(m);
        let (cc, cc2) = self.cc.split_at_mut(m);
        let (segment, segment2) = self.segment.split_at_mut(m);
        let (eps_fl, eps_fl2) = self.eps_fl.split_at_mut(f);
        let (eps_fh, eps_fh2) = self.eps_fh.split_at_mut(f);
        let (eps_f, eps_f2) = self.eps_f.split_at_mut(f);
        (
            ResultSlots { eps_c, eps_l, eps_u, e_t, cc, segment, eps_fl, eps_fh, eps_f },
            ResultSlots {
                eps_c: eps_c2,
                eps_l: eps_l2,
                eps_u: eps_u2,
                e_t: e_t2,
                cc: cc2,
                segment: segment2,
                eps_fl: eps_fl2,
                eps_fh: eps_fh2,
                eps_f: eps_f2,
            },
        )
    }

    #[inline(always)]
    fn put(&mut self, i: usize, p: &PointErrors) {
        self.eps_c[i] = p.eps_c;
        self.eps_l[i] = p.eps_l;
        self.eps_u[i] = p.eps_u;
        self.e_t[i] = p.e_t;
        self.cc[i] = p.cc;
        self.segment[i] = p.segment as u32;
        if !self.eps_fl.is_empty() {
            self.eps_fl[i] = p.eps_fl;
            self.eps_fh[i] = p.eps_fh;
            self.eps_f[i] = p.eps_f;
        }
    }
}

/// Convenience: per-sample errors of `act_clu` against `ref_clu`.
pub fn contour_error_cl(
    ref_clu: &[f64],
    act_clu: &[f64],
    tool: Tool,
    tilt_deg: f64,
    yaw_deg: f64,
    opts: ContourOptions,
) -> Result<ContourResult> {
    let nr = check_rows("ref_clu", ref_clu)?;
    let na = check_rows("act_clu", act_clu)?;
    if nr != na {
        return Err(OgaError::input(
            "act_clu",
            format!("has {na} samples but ref_clu has {nr}: both must be sampled at the same instants"),
        ));
    }
    ContourReference::new(ref_clu, tool, tilt_deg, yaw_deg, opts)?.evaluate(act_clu)
}

/// Summary statistics of a signed error (mm in, mm out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Mean |ε|, (3.4).
    pub mean_abs: f64,
    pub rms: f64,
    pub max_abs: f64,
    /// Largest positive value (under-cut), 0 if none.
    pub max_under: f64,
    /// Most negative value (over-cut), 0 if none.
    pub max_over: f64,
}

impl ErrorStats {
    pub fn of(eps: &[f64]) -> ErrorStats {
        let n = eps.len().max(1) as f64;
        let mut s = ErrorStats { mean_abs: 0.0, rms: 0.0, max_abs: 0.0, max_under: 0.0, max_over: 0.0 };
        for &e in eps {
            s.mean_abs += e.abs();
            s.rms += e * e;
            s.max_abs = s.max_abs.max(e.abs());
            s.max_under = s.max_under.max(e);
            s.max_over = s.max_over.min(e);
        }
        s.mean_abs /= n;
        s.rms = (s.rms / n).sqrt();
        s
    }
}
