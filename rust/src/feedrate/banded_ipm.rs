//! A primal-dual interior-point solver (Mehrotra predictor–corrector) for
//! linear programs whose rows each touch a few consecutive variables:
//!
//! ```text
//!   min cᵀx   s.t.   l ≤ x ≤ u,   lo_r ≤ a_rᵀx ≤ hi_r   (r = 1..m),
//! ```
//!
//! where row r's nonzeros lie in the columns `start_r .. start_r + W`.
//!
//! # Why a solver of its own
//! The jerk-limited feed LP ([`super::jerk_lp`]) has exactly this form: its
//! variables are b_i = ṡ² on the grid and every row (acceleration, pseudo-jerk)
//! is a stencil over b_{i−1}, b_i, b_{i+1}. The normal-equation matrix
//! M = D_x + Aᵀ D A of an interior-point step is then banded with half
//! bandwidth W − 1, so a banded Cholesky factors it in O(n·W²) and one
//! iteration costs O(n·W² + m·W), where a general sparse solver (Clarabel)
//! spends most of its time on symbolic work, a quasi-definite KKT system of
//! n + m unknowns and its regularisation for 2000 variables and 20 000 rows.
//!
//! # Algorithm
//! Each side of every row gets a slack (s = hi − aᵀx ≥ 0, t = aᵀx − lo ≥ 0)
//! and a dual; the box slacks are x − l and u − x themselves, so the box holds
//! exactly at every iterate (steps stay strictly inside it). From a centred
//! infeasible start (every complementarity product 1), each iteration solves
//! the Newton system of the perturbed KKT conditions twice with one
//! factorisation of M (Mehrotra 1992): the affine-scaling predictor, then the
//! corrector with the centring σ = (μ_aff/μ)³ and the second-order term
//! Δs_aff∘Δz_aff. Primal and dual steps take separate lengths (a fraction
//! 0.995 of the way to the boundary). One step of iterative refinement on
//! the normal equations keeps the direction accurate when M is badly scaled
//! near the optimum. The objective is scaled to ‖c‖∞ = 1 inside.
//!
//! # Feasibility of the answer
//! An infeasible-start method ends with a small primal residual: a·x may
//! exceed a row by it. The rows are therefore solved tightened inward by
//! δ_r = [`Settings::inward`]·(hi_r − lo_r) on each side, and the method
//! stops only once every row's residual is below δ_r/2: the returned x
//! satisfies every original row with a margin of at least δ_r/2 (far above
//! the rounding of a·x) and the box exactly. The optimum moves by O(δ).
//!
//! Deterministic: a fixed sequence of floating-point operations, no threads.

/// One row lo ≤ Σ_k coef[k]·x[start + k] ≤ hi.
#[derive(Debug, Clone, Copy)]
pub struct BandRow<const W: usize> {
    pub start: usize,
    pub coef: [f64; W],
    pub lo: f64,
    pub hi: f64,
}

/// The LP min cᵀx s.t. lower ≤ x ≤ upper and the `rows` (every row's
/// columns inside 0..n).
#[derive(Debug, Clone, Default)]
pub struct BandedLp<const W: usize> {
    pub c: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub rows: Vec<BandRow<W>>,
}

/// Tolerances of [`solve`].
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    pub max_iter: usize,
    /// Stop when the complementarity gap is below this fraction of
    /// max(1, |cᵀx|) (objective scaled to ‖c‖∞ = 1) ...
    pub tol_gap: f64,
    /// ... and every component of the dual residual c + Aᵀy − z below this
    /// fraction of the sum of its terms' magnitudes (at least 1).
    pub tol_dual: f64,
    /// Inward tightening of each row as a fraction of its range (see the
    /// module docs); also the primal residual tolerance (half of it).
    pub inward: f64,
}

/// The gap and dual tolerances are Clarabel's defaults (the reference the
/// tests compare with).
impl Default for Settings {
    fn default() -> Self {
        Settings { max_iter: 100, tol_gap: 1e-8, tol_dual: 1e-8, inward: 1e-9 }
    }
}

/// The solution of [`solve`].
#[derive(Debug, Clone)]
pub struct Solution {
    pub x: Vec<f64>,
    /// cᵀx (unscaled).
    pub objective: f64,
    pub iterations: usize,
}

/// Why [`solve`] found no solution.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// The data are malformed (message says which).
    Input(String),
    /// No convergence within the iterations (or a step collapsed): the LP is
    /// infeasible, or has no interior, or is too badly scaled.
    NotConverged { iterations: usize, primal: f64, dual: f64, gap: f64 },
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Input(m) => write!(f, "{m}"),
            Failure::NotConverged { iterations, primal, dual, gap } => write!(
                f,
                "no convergence after {iterations} iterations (primal residual {primal:.3e}, dual {dual:.3e}, gap {gap:.3e})"
            ),
        }
    }
}

/// Symmetric banded matrix, lower band: `band[i][k]` = M(i, i − k).
struct Band<const W: usize> {
    band: Vec<[f64; W]>,
}

impl<const W: usize> Band<W> {
    fn zeros(n: usize) -> Self {
        Band { band: vec![[0.0; W]; n] }
    }

    /// y = M x.
    fn mul(&self, x: &[f64], y: &mut [f64]) {
        let n = x.len();
        for (i, yi) in y.iter_mut().enumerate() {
            let row = &self.band[i];
            let mut acc = row[0] * x[i];
            for k in 1..W {
                if i >= k {
                    acc += row[k] * x[i - k];
                }
                if i + k < n {
                    acc += self.band[i + k][k] * x[i + k];
                }
            }
            *yi = acc;
        }
    }

    /// Cholesky factor L (same band layout) of M = L Lᵀ. A pivot that
    /// rounding has driven to or below `floor_rel` times its diagonal is
    /// replaced by a huge one: that direction gets (almost) no step, the
    /// usual safeguard of normal-equation interior-point codes.
    fn cholesky(&self, floor_rel: f64) -> Band<W> {
        let n = self.band.len();
        let mut l = Band::<W>::zeros(n);
        for i in 0..n {
            for k in (1..W).rev() {
                if i < k {
                    continue;
                }
                let j = i - k;
                // Σ_p L(i,p) L(j,p) over p < j within both bands
                let mut sum = self.band[i][k];
                for p in (i + 1).saturating_sub(W)..j {
                    sum -= l.band[i][i - p] * l.band[j][j - p];
                }
                l.band[i][k] = sum / l.band[j][0];
            }
            let mut d = self.band[i][0];
            for k in 1..W.min(i + 1) {
                d -= l.band[i][k] * l.band[i][k];
            }
            l.band[i][0] = if d > floor_rel * self.band[i][0] && d > 0.0 { d.sqrt() } else { 1e64 };
        }
        l
    }

    /// Solves L Lᵀ x = b in place (self = L).
    fn solve_factored(&self, x: &mut [f64]) {
        let n = x.len();
        for i in 0..n {
            let mut v = x[i];
            for k in 1..W.min(i + 1) {
                v -= self.band[i][k] * x[i - k];
            }
            x[i] = v / self.band[i][0];
        }
        for i in (0..n).rev() {
            let mut v = x[i];
            for k in 1..W {
                if i + k < n {
                    v -= self.band[i + k][k] * x[i + k];
                }
            }
            x[i] = v / self.band[i][0];
        }
    }
}

fn row_dot<const W: usize>(r: &BandRow<W>, x: &[f64]) -> f64 {
    let mut acc = 0.0;
    for k in 0..W {
        acc += r.coef[k] * x[r.start + k];
    }
    acc
}

/// Largest α with w + α·dw ≥ 0 (w > 0; infinite when dw ≥ 0). The step
/// length is the minimum of these over all components, taken in separate
/// running minima so that the divisions do not wait for each other (the
/// minimum of a set does not depend on the order).
#[inline]
fn ratio_to_boundary(w: f64, dw: f64) -> f64 {
    if dw < 0.0 {
        -w / dw
    } else {
        f64::INFINITY
    }
}

/// The row-side part of a search direction (the box part is Δx itself).
struct RowStep {
    s: Vec<f64>,
    t: Vec<f64>,
    y: Vec<f64>,
    v: Vec<f64>,
}

/// A search direction.
struct Direction {
    x: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
    rows: RowStep,
}

impl Direction {
    fn zeros(n: usize, m: usize) -> Self {
        Direction {
            x: vec![0.0; n],
            zl: vec![0.0; n],
            zu: vec![0.0; n],
            rows: RowStep { s: vec![0.0; m], t: vec![0.0; m], y: vec![0.0; m], v: vec![0.0; m] },
        }
    }
}

/// Solves the LP (see the module docs). The box must satisfy lower < upper
/// (finite) and every row lo < hi (finite).
// The kernel runs over many parallel arrays by index.
#[allow(clippy::needless_range_loop)]
pub fn solve<const W: usize>(lp: &BandedLp<W>, settings: &Settings) -> Result<Solution, Failure> {
    let n = lp.c.len();
    let m = lp.rows.len();
    if lp.lower.len() != n || lp.upper.len() != n {
        return Err(Failure::Input(format!("{n} costs but {} / {} bounds", lp.lower.len(), lp.upper.len())));
    }
    let bad_box = |i: usize| !(lp.lower[i].is_finite() && lp.upper[i].is_finite()) || lp.lower[i] >= lp.upper[i];
    if let Some(i) = (0..n).find(|&i| bad_box(i)) {
        return Err(Failure::Input(format!(
            "variable {i}: bounds [{}, {}] (need finite lower < upper)",
            lp.lower[i], lp.upper[i]
        )));
    }
    let bad_row = |r: &BandRow<W>| r.start + W > n || !(r.lo.is_finite() && r.hi.is_finite()) || r.lo >= r.hi;
    if let Some(r) = lp.rows.iter().position(bad_row) {
        return Err(Failure::Input(format!("row {r}: columns outside 0..{n} or an empty or infinite range")));
    }
    if n == 0 {
        return Ok(Solution { x: Vec::new(), objective: 0.0, iterations: 0 });
    }
    let cscale = lp.c.iter().fold(0.0f64, |a, &c| a.max(c.abs()));
    let cscale = if cscale > 0.0 { cscale } else { 1.0 };
    let c: Vec<f64> = lp.c.iter().map(|&x| x / cscale).collect();
    let rows = &lp.rows;
    // tightened row sides
    let delta: Vec<f64> = rows.iter().map(|r| settings.inward * (r.hi - r.lo)).collect();
    let hi: Vec<f64> = rows.iter().zip(&delta).map(|(r, d)| r.hi - d).collect();
    let lo: Vec<f64> = rows.iter().zip(&delta).map(|(r, d)| r.lo + d).collect();
    let (l, u) = (&lp.lower, &lp.upper);

    // Centred infeasible start: x mid-box, slacks from the rows (floored at
    // a quarter of each row's range), every product w·z = 1.
    let mut x: Vec<f64> = (0..n).map(|i| 0.5 * (l[i] + u[i])).collect();
    // x − l and u − x, stepped on their own so that a variable at a bound
    // keeps its distance to it in full relative precision.
    let mut wl: Vec<f64> = (0..n).map(|i| x[i] - l[i]).collect();
    let mut wu: Vec<f64> = (0..n).map(|i| u[i] - x[i]).collect();
    let mut zl: Vec<f64> = wl.iter().map(|w| 1.0 / w).collect();
    let mut zu: Vec<f64> = wu.iter().map(|w| 1.0 / w).collect();
    let (mut s, mut t) = (vec![0.0; m], vec![0.0; m]);
    for (k, r) in rows.iter().enumerate() {
        let ax = row_dot(r, &x);
        let floor = 0.25 * (hi[k] - lo[k]);
        s[k] = (hi[k] - ax).max(floor);
        t[k] = (ax - lo[k]).max(floor);
    }
    let mut y: Vec<f64> = s.iter().map(|w| 1.0 / w).collect();
    let mut v: Vec<f64> = t.iter().map(|w| 1.0 / w).collect();
    let n_pairs = (2 * n + 2 * m) as f64;

    let mut rd = vec![0.0; n];
    let mut rd_size = vec![0.0; n];
    let (mut rh, mut rl) = (vec![0.0; m], vec![0.0; m]);
    let (mut inv_s, mut inv_t) = (vec![0.0; m], vec![0.0; m]);
    let mut mat = Band::<W>::zeros(n);
    let mut dir = Direction::zeros(n, m);
    let mut aff = Direction::zeros(n, m);
    let mut rhs = vec![0.0; n];
    let mut tmp = vec![0.0; n];
    let mut last = (f64::INFINITY, f64::INFINITY, f64::INFINITY);

    for iter in 0..settings.max_iter {
        // One pass over the box and one over the rows: residuals, gap, the
        // dual residual's size and the normal matrix
        // M = diag(zl/wl + zu/wu) + Aᵀ diag(y/s + v/t) A.
        let mut gap = 0.0;
        for i in 0..n {
            rd[i] = c[i] - zl[i] + zu[i];
            rd_size[i] = c[i].abs() + zl[i] + zu[i];
            gap += wl[i] * zl[i] + wu[i] * zu[i];
            mat.band[i] = [0.0; W];
            mat.band[i][0] = zl[i] / wl[i] + zu[i] / wu[i];
        }
        let mut primal_ok = true;
        let mut primal_res = 0.0f64;
        for (k, r) in rows.iter().enumerate() {
            let ax = row_dot(r, &x);
            rh[k] = ax + s[k] - hi[k];
            rl[k] = ax - t[k] - lo[k];
            primal_ok &= rh[k].abs() <= 0.5 * delta[k] && rl[k].abs() <= 0.5 * delta[k];
            primal_res = primal_res.max(rh[k].abs()).max(rl[k].abs());
            gap += s[k] * y[k] + t[k] * v[k];
            inv_s[k] = 1.0 / s[k];
            inv_t[k] = 1.0 / t[k];
            let w = y[k] - v[k];
            let d = y[k] * inv_s[k] + v[k] * inv_t[k];
            for j in 0..W {
                let col = r.start + j;
                rd[col] += r.coef[j] * w;
                rd_size[col] += (r.coef[j] * w).abs();
                let dj = d * r.coef[j];
                for q in 0..=j {
                    mat.band[col][j - q] += dj * r.coef[q];
                }
            }
        }
        let mu = gap / n_pairs;
        let pobj: f64 = c.iter().zip(&x).map(|(a, b)| a * b).sum();
        let dual_res = rd.iter().zip(&rd_size).fold(0.0f64, |a, (&r, &sz)| a.max(r.abs() / sz.max(1.0)));
        last = (primal_res, dual_res, gap);
        if primal_ok && dual_res <= settings.tol_dual && gap <= settings.tol_gap * pobj.abs().max(1.0) {
            // x from its distance to the nearer bound (inside the box
            // exactly); it differs from the iterate by rounding only, which
            // the rows' margin δ/2 covers: checked on the original rows.
            let x: Vec<f64> = (0..n).map(|i| if wl[i] <= wu[i] { l[i] + wl[i] } else { u[i] - wu[i] }).collect();
            let inside = (0..n).all(|i| l[i] <= x[i] && x[i] <= u[i])
                && rows.iter().all(|r| {
                    let v = row_dot(r, &x);
                    r.lo <= v && v <= r.hi
                });
            if inside {
                let objective = lp.c.iter().zip(&x).map(|(a, b)| a * b).sum();
                return Ok(Solution { x, objective, iterations: iter });
            }
        }
        let chol = mat.cholesky(1e-30);

        // One Newton solve for the complementarity residuals
        // rc = w∘z + (Δw∘Δz of `corr`) − target, with the same factor;
        // returns the primal and dual step lengths to the boundary (≤ 1).
        let newton = |corr: Option<(&Direction, f64)>, out: &mut Direction, rhs: &mut [f64], tmp: &mut [f64]| {
            let target = corr.map_or(0.0, |(_, sm)| sm);
            let (cd, cr) = match corr {
                Some((d, _)) => (Some((&d.x, &d.zl, &d.zu)), Some(&d.rows)),
                None => (None, None),
            };
            let rc_l = |i: usize| wl[i] * zl[i] + cd.map_or(0.0, |(dx, dzl, _)| dx[i] * dzl[i]) - target;
            let rc_u = |i: usize| wu[i] * zu[i] - cd.map_or(0.0, |(dx, _, dzu)| dx[i] * dzu[i]) - target;
            let rc_s = |k: usize| s[k] * y[k] + cr.map_or(0.0, |d| d.s[k] * d.y[k]) - target;
            let rc_t = |k: usize| t[k] * v[k] + cr.map_or(0.0, |d| d.t[k] * d.v[k]) - target;
            for i in 0..n {
                rhs[i] = -rd[i] - rc_l(i) / wl[i] + rc_u(i) / wu[i];
            }
            for (k, r) in rows.iter().enumerate() {
                let w = (y[k] * rh[k] - rc_s(k)) * inv_s[k] + (rc_t(k) + v[k] * rl[k]) * inv_t[k];
                for j in 0..W {
                    rhs[r.start + j] -= r.coef[j] * w;
                }
            }
            out.x.copy_from_slice(rhs);
            chol.solve_factored(&mut out.x);
            // one step of iterative refinement
            mat.mul(&out.x, tmp);
            for i in 0..n {
                tmp[i] = rhs[i] - tmp[i];
            }
            chol.solve_factored(tmp);
            let mut m = [1.0f64; 4];
            for i in 0..n {
                let dx = out.x[i] + tmp[i];
                out.x[i] = dx;
                out.zl[i] = (-rc_l(i) - zl[i] * dx) / wl[i];
                out.zu[i] = (-rc_u(i) + zu[i] * dx) / wu[i];
                m[0] = m[0].min(ratio_to_boundary(wl[i], dx));
                m[1] = m[1].min(ratio_to_boundary(wu[i], -dx));
                m[2] = m[2].min(ratio_to_boundary(zl[i], out.zl[i]));
                m[3] = m[3].min(ratio_to_boundary(zu[i], out.zu[i]));
            }
            let o = &mut out.rows;
            for (k, r) in rows.iter().enumerate() {
                let adx = row_dot(r, &out.x);
                o.s[k] = -rh[k] - adx;
                o.t[k] = rl[k] + adx;
                o.y[k] = (-rc_s(k) - y[k] * o.s[k]) * inv_s[k];
                o.v[k] = (-rc_t(k) - v[k] * o.t[k]) * inv_t[k];
                m[0] = m[0].min(ratio_to_boundary(s[k], o.s[k]));
                m[1] = m[1].min(ratio_to_boundary(t[k], o.t[k]));
                m[2] = m[2].min(ratio_to_boundary(y[k], o.y[k]));
                m[3] = m[3].min(ratio_to_boundary(v[k], o.v[k]));
            }
            (m[0].min(m[1]), m[2].min(m[3]))
        };

        let (ap, ad) = newton(None, &mut aff, &mut rhs, &mut tmp);
        let mut gap_aff = 0.0;
        for i in 0..n {
            let dx = ap * aff.x[i];
            gap_aff += (wl[i] + dx) * (zl[i] + ad * aff.zl[i]) + (wu[i] - dx) * (zu[i] + ad * aff.zu[i]);
        }
        let a = &aff.rows;
        for k in 0..m {
            gap_aff += (s[k] + ap * a.s[k]) * (y[k] + ad * a.y[k]) + (t[k] + ap * a.t[k]) * (v[k] + ad * a.v[k]);
        }
        let sigma = (gap_aff / gap).clamp(0.0, 1.0).powi(3);
        let (ap, ad) = newton(Some((&aff, sigma * mu)), &mut dir, &mut rhs, &mut tmp);
        let (ap, ad) = (0.995 * ap, 0.995 * ad);
        if !(ap > 1e-14 || ad > 1e-14) || !ap.is_finite() || !ad.is_finite() {
            break;
        }
        for i in 0..n {
            let dx = ap * dir.x[i];
            x[i] += dx;
            wl[i] += dx;
            wu[i] -= dx;
            zl[i] += ad * dir.zl[i];
            zu[i] += ad * dir.zu[i];
        }
        let d = &dir.rows;
        for k in 0..m {
            s[k] += ap * d.s[k];
            t[k] += ap * d.t[k];
            y[k] += ad * d.y[k];
            v[k] += ad * d.v[k];
        }
    }
    Err(Failure::NotConverged { iterations: settings.max_iter, primal: last.0, dual: last.1, gap: last.2 })
}

/// The same LP solved by Clarabel (a general sparse conic interior-point
/// method): the reference [`solve`] is compared with (tests, and the
/// planner's `LpSolver::Clarabel`). Returns x (Clarabel's, not moved inside
/// the rows: it may violate them by its tolerance) or Clarabel's status.
pub fn solve_reference<const W: usize>(lp: &BandedLp<W>) -> Result<Vec<f64>, String> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
    let n = lp.c.len();
    let (mut ri, mut ci, mut vi, mut h) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut r = 0;
    for i in 0..n {
        for (sign, b) in [(1.0, lp.upper[i]), (-1.0, -lp.lower[i])] {
            ri.push(r);
            ci.push(i);
            vi.push(sign);
            h.push(b);
            r += 1;
        }
    }
    for row in &lp.rows {
        for (sign, b) in [(1.0, row.hi), (-1.0, -row.lo)] {
            for k in 0..W {
                if row.coef[k] != 0.0 {
                    ri.push(r);
                    ci.push(row.start + k);
                    vi.push(sign * row.coef[k]);
                }
            }
            h.push(b);
            r += 1;
        }
    }
    let a = CscMatrix::new_from_triplets(r, n, ri, ci, vi);
    let p = CscMatrix::<f64>::zeros((n, n));
    let settings =
        DefaultSettingsBuilder::default().verbose(false).max_iter(200).build().map_err(|e| format!("{e:?}"))?;
    let mut solver =
        DefaultSolver::new(&p, &lp.c, &a, &h, &[NonnegativeConeT(r)], settings).map_err(|e| format!("{e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
        other => Err(format!("{other:?}")),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn clarabel_objective<const W: usize>(lp: &BandedLp<W>) -> f64 {
        let x = solve_reference(lp).unwrap();
        lp.c.iter().zip(&x).map(|(a, b)| a * b).sum()
    }

    /// x satisfies the box and every row exactly (as f64 evaluates them).
    pub(crate) fn feasible<const W: usize>(lp: &BandedLp<W>, x: &[f64]) -> bool {
        x.iter().zip(&lp.lower).zip(&lp.upper).all(|((x, l), u)| l <= x && x <= u)
            && lp.rows.iter().all(|r| {
                let v = row_dot(r, x);
                r.lo <= v && v <= r.hi
            })
    }

    /// splitmix64: a deterministic test stream of uniforms in [0, 1).
    pub(crate) struct Uniform(u64);
    impl Uniform {
        pub(crate) fn new(seed: u64) -> Self {
            Uniform(seed)
        }
        pub(crate) fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A random LP of `n` variables with `per` rows of width W per column,
    /// feasible with an interior by construction (every row holds a random
    /// interior point with a random margin on each side).
    fn random_lp<const W: usize>(rng: &mut Uniform, n: usize, per: usize) -> BandedLp<W> {
        let lower: Vec<f64> = (0..n).map(|_| -rng.next()).collect();
        let upper: Vec<f64> = (0..n).map(|_| 0.1 + 2.0 * rng.next()).collect();
        let xin: Vec<f64> = (0..n).map(|i| lower[i] + (0.1 + 0.8 * rng.next()) * (upper[i] - lower[i])).collect();
        let mut rows = Vec::new();
        for start in 0..=n - W {
            for _ in 0..per {
                // coefficients over four decades, like the jerk stencils
                let coef: [f64; W] = std::array::from_fn(|_| (rng.next() - 0.5) * 10f64.powf(4.0 * rng.next()));
                let r0 = BandRow { start, coef, lo: 0.0, hi: 0.0 };
                let v = row_dot(&r0, &xin);
                let scale = coef.iter().fold(0.0f64, |a, c| a.max(c.abs()));
                rows.push(BandRow {
                    lo: v - 0.3 * scale * rng.next() - 1e-3,
                    hi: v + 0.3 * scale * rng.next() + 1e-3,
                    ..r0
                });
            }
        }
        let c: Vec<f64> = (0..n).map(|_| rng.next() - 0.7).collect();
        BandedLp { c, lower, upper, rows }
    }

    /// Random banded LPs (widths 3 and 4, up to 400 variables and 1600
    /// rows): the banded solver's optimum equals Clarabel's to 1e-6
    /// (relative), and its x satisfies the box and every row exactly.
    #[test]
    fn random_banded_lps_match_clarabel_and_are_feasible() {
        let mut rng = Uniform::new(7);
        for case in 0..24 {
            let n = 20 + (case * 17) % 380;
            let per = 1 + case % 4;
            let (obj, ref_obj, ok) = if case % 2 == 0 {
                let lp = random_lp::<3>(&mut rng, n, per);
                let sol = solve(&lp, &Settings::default()).unwrap_or_else(|e| panic!("case {case}: {e}"));
                (sol.objective, clarabel_objective(&lp), feasible(&lp, &sol.x))
            } else {
                let lp = random_lp::<4>(&mut rng, n, per);
                let sol = solve(&lp, &Settings::default()).unwrap_or_else(|e| panic!("case {case}: {e}"));
                (sol.objective, clarabel_objective(&lp), feasible(&lp, &sol.x))
            };
            assert!(ok, "case {case}: infeasible answer");
            assert!(
                (obj - ref_obj).abs() <= 1e-6 * ref_obj.abs().max(1.0),
                "case {case} (n = {n}): banded {obj} vs Clarabel {ref_obj}"
            );
        }
    }

    /// The banded Cholesky solves a random SPD pentadiagonal system to
    /// rounding (checked against the band product).
    #[test]
    fn banded_cholesky_solves() {
        let mut rng = Uniform::new(3);
        let n = 200;
        let mut m = Band::<3>::zeros(n);
        for i in 0..n {
            m.band[i] = [5.0 + rng.next(), rng.next() - 0.5, rng.next() - 0.5];
        }
        let x: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let mut b = vec![0.0; n];
        m.mul(&x, &mut b);
        let l = m.cholesky(1e-30);
        l.solve_factored(&mut b);
        assert!(b.iter().zip(&x).all(|(a, e)| (a - e).abs() < 1e-12));
    }

    /// Malformed data are refused, naming what is wrong.
    #[test]
    fn bad_bounds_are_refused() {
        let lp = BandedLp::<3> { c: vec![1.0; 3], lower: vec![0.0; 3], upper: vec![1.0, 0.0, 1.0], rows: vec![] };
        let e = solve(&lp, &Settings::default()).unwrap_err();
        assert!(e.to_string().contains("variable 1"), "{e}");
    }
}
