//! The last step of reading a part program: programmed arcs (APT `CIRCLE/`,
//! G-code `G2`/`G3`) become rows of the toolpath table.
//!
//! Convention (the readers' `PathBuilder`): an arc ends at block row `r`
//! and is sampled at the parameters t = k/N, k = 1..N; its point k is
//!
//!   p(t) = c + ρ (cos φ e₁ + sin φ e₂) + (a₀ + h t) n,   φ = θ t,  e₂ = n × e₁,
//!
//! with c the centre, n the unit axis (counterclockwise about it), e₁ the
//! unit direction from the axis to the start point, ρ the radius, θ the
//! sweep, a₀ the start's axial offset and h the axial rise (helices). The
//! tool axis is interpolated linearly from the start's u₀ to the end's u₁
//! and renormalised to |u₁|, the rotary words linearly; the last point is
//! the end row itself (no rounding drift at the block's end).
//!
//! The readers check every arc (radius, end on the circle, sweep) and
//! compute the geometry and cos φ, sin φ in NumPy; this file only writes the
//! rows, with the same arithmetic in the same order as the NumPy expression
//! it replaces (no fused multiply-add), so the rows are the same bits. It
//! exists because that expression, dozens of passes over (S, 3) arrays,
//! cost about as much as reading the file's statements.

use crate::errors::{OgaError, Result};

/// Columns of a block row: x, y, z (mm), i, j, k, and the two rotary words
/// (deg) of joint-form programs.
pub const BLOCK_COLUMNS: usize = 8;

/// Columns of an arc's geometry: centre (3), unit axis n (3), e₁ (3),
/// radius ρ, axial start a₀, axial rise h (mm), the start's tool axis u₀ (3)
/// and rotary words (2).
pub const ARC_COLUMNS: usize = 17;

const CENTRE: usize = 0;
const AXIS: usize = 3;
const E1: usize = 6;
const RADIUS: usize = 9;
const AXIAL0: usize = 10;
const RISE: usize = 11;
const U0: usize = 12;
const ROT0: usize = 15;

/// The buffers the readers hand over: `blocks` row-major (n,
/// [`BLOCK_COLUMNS`]); `arcs` row-major (m, [`ARC_COLUMNS`]); `end_row` the
/// strictly increasing block row of each arc; `steps` its number of samples
/// N ≥ 1; `cos_phi`, `sin_phi` the Σ steps values of cos φ, sin φ, arc after
/// arc.
#[derive(Debug, Clone, Copy)]
pub struct ArcBuffers<'a> {
    pub blocks: &'a [f64],
    pub arcs: &'a [f64],
    pub end_row: &'a [i64],
    pub steps: &'a [i64],
    pub cos_phi: &'a [f64],
    pub sin_phi: &'a [f64],
}

/// The block rows with every arc's end row replaced by its samples, as a
/// row-major (S, [`BLOCK_COLUMNS`]) buffer; S = blocks − arcs + Σ steps.
pub fn arc_rows(buffers: &ArcBuffers<'_>) -> Result<Vec<f64>> {
    let n = buffers.block_count()?;
    let ArcBuffers { blocks, arcs, end_row, steps, cos_phi, sin_phi } = *buffers;
    let samples = cos_phi.len();
    let mut out = Vec::with_capacity((n - end_row.len() + samples) * BLOCK_COLUMNS);
    let mut next_block = 0usize;
    let mut trig = 0usize;
    for (a, (&row, &nsteps)) in end_row.iter().zip(steps).enumerate() {
        let row = row as usize;
        out.extend_from_slice(&blocks[next_block * BLOCK_COLUMNS..row * BLOCK_COLUMNS]);
        let end = &blocks[row * BLOCK_COLUMNS..(row + 1) * BLOCK_COLUMNS];
        let g = &arcs[a * ARC_COLUMNS..(a + 1) * ARC_COLUMNS];
        let nsteps = nsteps as usize;
        sample_arc(g, end, nsteps, &cos_phi[trig..trig + nsteps], &sin_phi[trig..trig + nsteps], &mut out);
        trig += nsteps;
        next_block = row + 1;
    }
    out.extend_from_slice(&blocks[next_block * BLOCK_COLUMNS..]);
    Ok(out)
}

/// Rows k = 1..N of one arc ending at block row `end`.
fn sample_arc(g: &[f64], end: &[f64], nsteps: usize, cos_phi: &[f64], sin_phi: &[f64], out: &mut Vec<f64>) {
    let vec3 = |at: usize| [g[at], g[at + 1], g[at + 2]];
    let (c, n, e1, u0) = (vec3(CENTRE), vec3(AXIS), vec3(E1), vec3(U0));
    // numpy.cross's component formulas
    let e2 = [n[1] * e1[2] - n[2] * e1[1], n[2] * e1[0] - n[0] * e1[2], n[0] * e1[1] - n[1] * e1[0]];
    let (radius, axial0, rise) = (g[RADIUS], g[AXIAL0], g[RISE]);
    let u1 = [end[3], end[4], end[5]];
    let u1_norm = (u1[0] * u1[0] + u1[1] * u1[1] + u1[2] * u1[2]).sqrt();
    let (rot0, rot1) = ([g[ROT0], g[ROT0 + 1]], [end[6], end[7]]);
    for k in 1..=nsteps {
        let t = k as f64 / nsteps as f64;
        let (cos, sin) = (cos_phi[k - 1], sin_phi[k - 1]);
        let mut row = [0.0; BLOCK_COLUMNS];
        if k == nsteps {
            row[..6].copy_from_slice(&end[..6]);
        } else {
            let axial = axial0 + rise * t;
            for d in 0..3 {
                row[d] = c[d] + radius * (cos * e1[d] + sin * e2[d]) + axial * n[d];
            }
            let u = [u0[0] + t * (u1[0] - u0[0]), u0[1] + t * (u1[1] - u0[1]), u0[2] + t * (u1[2] - u0[2])];
            let norm = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            let norm = if norm == 0.0 { 1.0 } else { norm };
            for d in 0..3 {
                row[3 + d] = u[d] / norm * u1_norm;
            }
        }
        for d in 0..2 {
            row[6 + d] = rot0[d] + t * (rot1[d] - rot0[d]);
        }
        out.extend_from_slice(&row);
    }
}

impl ArcBuffers<'_> {
    /// The number of blocks, after checking that the buffers fit together.
    fn block_count(&self) -> Result<usize> {
        let ArcBuffers { blocks, arcs, end_row, steps, cos_phi, sin_phi } = *self;
        let bad = |message: String| Err(OgaError::input("arcs", message));
        if blocks.len() % BLOCK_COLUMNS != 0 || arcs.len() % ARC_COLUMNS != 0 {
            return bad(format!("blocks need {BLOCK_COLUMNS} columns and arcs {ARC_COLUMNS}"));
        }
        let n = blocks.len() / BLOCK_COLUMNS;
        let m = arcs.len() / ARC_COLUMNS;
        if end_row.len() != m || steps.len() != m {
            return bad(format!("{m} arcs but {} end rows and {} step counts", end_row.len(), steps.len()));
        }
        let mut previous: i64 = -1;
        let mut total: i64 = 0;
        for (a, (&row, &s)) in end_row.iter().zip(steps).enumerate() {
            if row <= previous || row as usize >= n {
                return bad(format!("arc {a}: end row {row} is not after the previous arc's and below {n}"));
            }
            if s < 1 {
                return bad(format!("arc {a}: {s} samples (at least 1)"));
            }
            previous = row;
            total += s;
        }
        if cos_phi.len() != total as usize || sin_phi.len() != total as usize {
            return bad(format!("{total} samples but {} cosines and {} sines", cos_phi.len(), sin_phi.len()));
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bufs<'a>(
        blocks: &'a [f64],
        arcs: &'a [f64],
        end_row: &'a [i64],
        steps: &'a [i64],
        cos_phi: &'a [f64],
        sin_phi: &'a [f64],
    ) -> ArcBuffers<'a> {
        ArcBuffers { blocks, arcs, end_row, steps, cos_phi, sin_phi }
    }

    /// A quarter circle of radius 2 about (1, 0, 0) in the XY plane, between
    /// two straight blocks: its samples lie on the circle, the last one is
    /// the end block exactly, the straight blocks are copied.
    #[test]
    fn a_quarter_circle_lies_on_its_circle() {
        let start = [3.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let end = [1.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 10.0];
        let after = [1.0, 5.0, 0.0, 0.0, 0.0, 1.0, 0.0, 10.0];
        let blocks: Vec<f64> = [start, end, after].concat();
        let mut arc = [0.0; ARC_COLUMNS];
        arc[CENTRE] = 1.0;
        arc[AXIS + 2] = 1.0;
        arc[E1] = 1.0;
        arc[RADIUS] = 2.0;
        arc[U0 + 2] = 1.0;
        let n = 8;
        let phi: Vec<f64> = (1..=n).map(|k| std::f64::consts::FRAC_PI_2 * k as f64 / n as f64).collect();
        let cos: Vec<f64> = phi.iter().map(|p| p.cos()).collect();
        let sin: Vec<f64> = phi.iter().map(|p| p.sin()).collect();
        let rows = arc_rows(&bufs(&blocks, &arc, &[1], &[n as i64], &cos, &sin)).unwrap();
        assert_eq!(rows.len(), (2 + n) * BLOCK_COLUMNS);
        assert_eq!(&rows[..BLOCK_COLUMNS], &start);
        for k in 1..=n {
            let r = &rows[k * BLOCK_COLUMNS..(k + 1) * BLOCK_COLUMNS];
            let radius = ((r[0] - 1.0).powi(2) + r[1].powi(2)).sqrt();
            assert!((radius - 2.0).abs() < 1e-12, "sample {k} at radius {radius}");
            assert_eq!(&r[3..6], &[0.0, 0.0, 1.0]);
            assert!((r[7] - 10.0 * k as f64 / n as f64).abs() < 1e-12);
        }
        assert_eq!(&rows[n * BLOCK_COLUMNS..(n + 1) * BLOCK_COLUMNS - 2], &end[..6]);
        assert_eq!(&rows[(n + 1) * BLOCK_COLUMNS..], &after);
    }

    #[test]
    fn buffers_that_do_not_fit_are_refused() {
        let blocks = [0.0; 2 * BLOCK_COLUMNS];
        let arc = [0.0; ARC_COLUMNS];
        let one = [1.0];
        assert!(arc_rows(&bufs(&blocks, &arc, &[2], &[1], &one, &one)).is_err(), "end row past the blocks");
        assert!(arc_rows(&bufs(&blocks, &arc, &[1], &[0], &[], &[])).is_err(), "no samples");
        assert!(arc_rows(&bufs(&blocks, &arc, &[1], &[2], &one, &one)).is_err(), "fewer cosines than samples");
        assert!(arc_rows(&bufs(&blocks[1..], &arc, &[1], &[1], &one, &one)).is_err(), "ragged blocks");
    }
}
