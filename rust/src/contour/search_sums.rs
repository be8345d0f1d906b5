//! Σ ε_C² of search candidates over a horizon from one actual state (the
//! batch entry point of the searches; its group kernel is `batch_group`).

use rayon::prelude::*;

use super::batch_group;
use super::{ActualState, ContourReference};
use crate::errors::{OgaError, Result};
use crate::tool::{norm, scale};

impl ContourReference {
    /// Batch entry point for the searches: Σ ε_C² over the horizon for each
    /// candidate, every candidate starting from the same state `start` (a copy
    /// of the state after the already simulated samples). `candidates` is
    /// row-major (n_cand, horizon, 6); `out` gets n_cand sums. No allocation per
    /// point; rayon over candidates; deterministic (no reduction across
    /// threads). A candidate with a non-finite value gets +∞. Candidates' tool
    /// axes are assumed to be unit vectors (FKT output).
    pub fn sum_sq_batch(&self, start: &ActualState, candidates: &[f64], horizon: usize, out: &mut [f64]) -> Result<()> {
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
        if start.seg_c as usize + 1 >= self.n_vertices() {
            return Err(OgaError::input("start", "segment index beyond the reference"));
        }
        // groups of `LANES` candidates per kernel call (`batch_group`); a last,
        // shorter group is padded with copies of its last candidate (a copy
        // agrees with it on every decision), a single one goes alone. Each sum
        // is bit for bit `sum_sq_one`'s, whatever the grouping.
        out.par_chunks_mut(batch_group::LANES).zip(candidates.par_chunks(batch_group::LANES * stride)).for_each(
            |(o, c)| {
                if o.len() >= 2 {
                    let last = o.len() - 1;
                    let cands: [&[f64]; batch_group::LANES] =
                        std::array::from_fn(|l| &c[l.min(last) * stride..(l.min(last) + 1) * stride]);
                    o.copy_from_slice(&self.sum_sq_group(start, cands)[..o.len()]);
                } else {
                    o[0] = self.sum_sq_one(start, c);
                }
            },
        );
        Ok(())
    }

    /// Σ ε_C² of one candidate (sequential; what `sum_sq_batch` runs per candidate).
    #[inline]
    pub fn sum_sq_one(&self, start: &ActualState, cand: &[f64]) -> f64 {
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
