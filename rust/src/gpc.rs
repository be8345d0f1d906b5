//! Generalized predictive control (Clarke 1987) of the position loop in RST
//! form, thesis Ch.4 §3, (4.6)–(4.11), Tables 4.3–4.5.
//!
//! Model (4.6), CARIMA: A(q⁻¹) y(t) = B(q⁻¹) u(t−1) + C(q⁻¹) ξ(t)/Δ, Δ = 1 − q⁻¹.
//! Cost (4.7): Σ_{j=N1..N2} (w(t+j) − ŷ(t+j))² + λ Σ_{j=1..Nu} Δu(t+j−1)².
//! Predictor (4.8) from the Diophantine equations
//!   C = E_j·A·Δ + q⁻ʲ F_j,     E_j·B = G_j·C + q⁻ʲ Γ_j   (deg E_j, G_j = j − 1),
//! so ŷ(t+j) = G_j Δu(t+j−1) + (Γ_j/C) Δu(t−1) + (F_j/C) y(t). With k the first
//! row of (GᵀG + λI)⁻¹Gᵀ (G the N2−N1+1 × Nu matrix of step-response
//! coefficients), the receding-horizon law is the RST controller (4.9)
//!   Δ·(C + q⁻¹ Σ k_j Γ_j) u(t) = −(Σ k_j F_j) y(t) + C(q⁻¹) Σ k_j qʲ w(t).
//!
//! When C has the root q = 1 (Table 4.5: C = (1 − q⁻¹)(1 − 0.8q⁻¹)(1 − 0.9q⁻¹)),
//! all three polynomials share the factor Δ, which is cancelled: the
//! controller loses its integral action (the point of that C, Ch.4 §3.3.2) and
//! the result is the same as a plain CARMA prediction with C′ = C/Δ — what
//! (4.11) prints, its "Δ(q⁻¹)S(q⁻¹)" being the whole left-hand side.
//!
//! Loop transfer for margins (Fig 4.16/4.17): the loop is broken at the plant
//! input (the controller output, where K^global of Fig 4.15 acts),
//!   L(q⁻¹) = K^global · R(q⁻¹)·q⁻¹B(q⁻¹) / (S(q⁻¹)·A(q⁻¹)),
//! which for this SISO loop equals the loop broken at the plant output. T is
//! outside the loop and does not affect the margins.

use nalgebra::DMatrix;
#[cfg(test)]
use nalgebra::DVector;

use crate::errors::{OgaError, Result};
use crate::linear::{self, check_poly, Margins};

/// An RST controller  S(q⁻¹) u(t) = −R(q⁻¹) y(t) + T(q) w(t).
#[derive(Debug, Clone, PartialEq)]
pub struct Rst {
    /// R(q⁻¹), coefficients of q⁰, q⁻¹, …
    pub r: Vec<f64>,
    /// The whole left-hand polynomial (printed Δ(q⁻¹)S(q⁻¹) in (4.11)), s[0] = 1.
    pub s: Vec<f64>,
    /// T(q): t[i] multiplies q^(t_first_power + i), lowest power first.
    pub t: Vec<f64>,
    pub t_first_power: i32,
    /// The gains k_j, j = N1..N2 (first row of (GᵀG + λI)⁻¹Gᵀ).
    pub k: Vec<f64>,
    /// How many common (1 − q⁻¹) factors were cancelled (1 for C with a root at 1).
    pub delta_cancelled: usize,
}

/// First `n` coefficients of the power series num/den (den[0] = 1).
fn series_div(num: &[f64], den: &[f64], n: usize) -> Vec<f64> {
    let mut rem = vec![0.0; n.max(num.len()) + den.len()];
    rem[..num.len()].copy_from_slice(num);
    let mut out = vec![0.0; n];
    for i in 0..n {
        let q = rem[i] / den[0];
        out[i] = q;
        if q != 0.0 {
            for (l, &d) in den.iter().enumerate() {
                rem[i + l] -= q * d;
            }
        }
    }
    out
}

/// q^j · (p − e·f): the coefficients of index ≥ j of p − e·f.
fn shifted_remainder(p: &[f64], e: &[f64], f: &[f64], j: usize) -> Vec<f64> {
    let ef = linear::polymul(e, f);
    let diff = linear::polyadd(p, &ef.iter().map(|x| -x).collect::<Vec<_>>());
    if diff.len() > j {
        diff[j..].to_vec()
    } else {
        vec![0.0]
    }
}

/// Validates and normalises the plant (a[0] = 1) and C (c[0] = 1).
pub fn check_model(a: &[f64], b: &[f64], c: &[f64]) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    check_poly("a", a)?;
    check_poly("b", b)?;
    check_poly("c", c)?;
    if a[0] == 0.0 {
        return Err(OgaError::input("a", "a[0] = 0: the model is improper (not causal) in q^-1"));
    }
    if b.iter().all(|&x| x == 0.0) {
        return Err(OgaError::input("b", "B(q^-1) is identically zero"));
    }
    if c[0] == 0.0 {
        return Err(OgaError::input("c", "c[0] = 0: C(q^-1) must be monic (nonzero leading coefficient)"));
    }
    let a0 = a[0];
    let an: Vec<f64> = a.iter().map(|x| x / a0).collect();
    let bn: Vec<f64> = b.iter().map(|x| x / a0).collect();
    let cn: Vec<f64> = c.iter().map(|x| x / c[0]).collect();
    for p in linear::roots(&an)? {
        if p.norm() >= 1.0 - 1e-12 && (p - 1.0).norm() > linear::INTEGRATOR_TOL {
            return Err(OgaError::input(
                "a",
                format!(
                    "unstable model: pole at z = {:.6}{:+.6}j (|z| = {:.6}); only poles inside the unit circle \
                     and integrators at z = 1 are accepted",
                    p.re,
                    p.im,
                    p.norm()
                ),
            ));
        }
    }
    for p in linear::roots(&cn)? {
        if p.norm() > 1.0 + 1e-9 {
            return Err(OgaError::input(
                "c",
                format!(
                    "C(q^-1) has a root at z = {:.6}{:+.6}j outside the unit circle (a root at 1 is allowed)",
                    p.re, p.im
                ),
            ));
        }
    }
    Ok((an, bn, cn))
}

/// GPC synthesis (see the module doc). `b` as in A y(t) = B u(t−1); horizons
/// 1 ≤ N1 ≤ N2, 1 ≤ Nu ≤ N2; λ ≥ 0.
pub fn design(a: &[f64], b: &[f64], c: &[f64], n1: usize, n2: usize, nu: usize, lam: f64) -> Result<Rst> {
    let (a, b, c) = check_model(a, b, c)?;
    if n1 < 1 {
        return Err(OgaError::input("n1", "N1 must be >= 1"));
    }
    if n2 < n1 {
        return Err(OgaError::input("n2", format!("N2 = {n2} < N1 = {n1}")));
    }
    if n2 > 100_000 {
        return Err(OgaError::input("n2", format!("N2 = {n2} is unreasonably large (max 100000)")));
    }
    if nu < 1 {
        return Err(OgaError::input("nu", "Nu must be >= 1"));
    }
    if nu > n2 {
        return Err(OgaError::input(
            "nu",
            format!("Nu = {nu} > N2 = {n2}: moves after the output horizon are not determined"),
        ));
    }
    if !(lam.is_finite() && lam >= 0.0) {
        return Err(OgaError::input("lam", format!("λ must be finite and >= 0, got {lam}")));
    }

    let at = linear::polymul(&a, &[1.0, -1.0]);
    // Step-response coefficients of B/A (impulse response of B/(AΔ)): ŷ(t+j)
    // gets g_{j−1} Δu(t).
    let g = series_div(&b, &at, n2);
    let m = n2 - n1 + 1;
    let mut gm = DMatrix::<f64>::zeros(m, nu);
    for i in 0..m {
        let j = n1 + i;
        for l in 0..nu {
            if j > l {
                gm[(i, l)] = g[j - 1 - l];
            }
        }
    }
    let mut h = gm.transpose() * &gm;
    for l in 0..nu {
        h[(l, l)] += lam;
    }
    let chol = h.clone().cholesky().ok_or_else(|| {
        OgaError::input(
            "lam",
            format!("GᵀG + λI is singular (λ = {lam}, Nu = {nu}): the horizons see no response to some moves; increase λ or N2, or reduce Nu"),
        )
    })?;
    let kmat = chol.solve(&gm.transpose());
    let k: Vec<f64> = (0..m).map(|i| kmat[(0, i)]).collect();

    let mut r = vec![0.0];
    let mut sg = vec![0.0];
    for (i, j) in (n1..=n2).enumerate() {
        let e = series_div(&c, &at, j);
        let f = shifted_remainder(&c, &e, &at, j);
        let eb = linear::polymul(&e, &b);
        let gj = series_div(&eb, &c, j);
        let gam = shifted_remainder(&eb, &gj, &c, j);
        r = linear::polyadd(&r, &f.iter().map(|x| k[i] * x).collect::<Vec<_>>());
        sg = linear::polyadd(&sg, &gam.iter().map(|x| k[i] * x).collect::<Vec<_>>());
    }
    let mut q1sg = vec![0.0];
    q1sg.extend(sg);
    let s_raw = linear::polyadd(&c, &q1sg);
    let mut s = linear::polymul(&[1.0, -1.0], &s_raw);
    // T·q^{−N2} = C(q⁻¹)·Σ_j k_j q^{−(N2−j)}, index i ↔ power q^{N2−i}.
    let mut kp = vec![0.0; m];
    for (i, j) in (n1..=n2).enumerate() {
        kp[n2 - j] = k[i];
    }
    let mut tq = linear::polymul(&c, &kp);

    // Cancel the common (1 − q⁻¹) factors introduced by a root of C at 1.
    let mut delta_cancelled = 0;
    let small = |p: &[f64]| {
        let v = linear::polyval_at_one(p).abs();
        let sc: f64 = p.iter().map(|x| x.abs()).sum();
        v <= 1e-9 * sc.max(f64::MIN_POSITIVE)
    };
    let c_has_delta = |c: &[f64]| small(c);
    let mut cc = c.clone();
    while c_has_delta(&cc) && cc.len() > 1 && small(&r) && small(&s) && small(&tq) && r.len() > 1 && tq.len() > 1 {
        cc = linear::deflate_delta(&cc).0;
        r = linear::deflate_delta(&r).0;
        s = linear::deflate_delta(&s).0;
        tq = linear::deflate_delta(&tq).0;
        delta_cancelled += 1;
    }
    let t_first_power = n2 as i32 - (tq.len() as i32 - 1);
    let t: Vec<f64> = tq.iter().rev().copied().collect();
    Ok(Rst { r: trim(r), s: trim(s), t, t_first_power, k, delta_cancelled })
}

fn trim(mut p: Vec<f64>) -> Vec<f64> {
    while p.len() > 1 && p[p.len() - 1] == 0.0 {
        p.pop();
    }
    p
}

fn check_rst(rst: &Rst) -> Result<()> {
    check_poly("rst.r", &rst.r)?;
    check_poly("rst.s", &rst.s)?;
    check_poly("rst.t", &rst.t)?;
    if rst.s[0] == 0.0 {
        return Err(OgaError::input("rst.s", "s[0] = 0: the controller is improper"));
    }
    Ok(())
}

/// T(1) and R(1): equal for zero static error on a plant with an integrator.
pub fn static_gains(rst: &Rst) -> (f64, f64) {
    (linear::polyval_at_one(&rst.r), rst.t.iter().sum())
}

/// Open loop broken at the plant input (see the module doc): (num, den) of
/// R·q⁻¹B / (S·A).
pub fn loop_tf(rst: &Rst, a: &[f64], b: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    check_rst(rst)?;
    let (a, b, _) = check_model(a, b, &[1.0])?;
    let mut qb = vec![0.0];
    qb.extend(b);
    Ok((linear::polymul(&rst.r, &qb), linear::polymul(&rst.s, &a)))
}

/// Characteristic polynomial A·S + K^global·q⁻¹B·R of the RST loop.
pub fn closed_loop_poly(rst: &Rst, a: &[f64], b: &[f64], k_global: f64) -> Result<Vec<f64>> {
    let (n, d) = loop_tf(rst, a, b)?;
    Ok(linear::closed_loop_den(&n, &d, k_global))
}

/// Margins of the RST loop (Fig 4.16/4.17) with the global gain K^global.
pub fn margins(rst: &Rst, a: &[f64], b: &[f64], dt: f64, k_global: f64) -> Result<Margins> {
    if !(k_global.is_finite() && k_global > 0.0) {
        return Err(OgaError::input("k_global", format!("must be finite and > 0, got {k_global}")));
    }
    let (n, d) = loop_tf(rst, a, b)?;
    let kn: Vec<f64> = n.iter().map(|x| k_global * x).collect();
    linear::margin(&kn, &d, dt)
}

/// Linear closed-loop simulation of the RST loop on A y = B u(t−1) from rest.
/// `w` is the setpoint for t = 0..n (w = 0 before, held at its last value
/// after, for the look-ahead of T(q)); the plant input is K^global·u(t) + d(t)
/// with `d_in` an optional input disturbance. Returns (y, u) with u the
/// controller output.
pub fn simulate(
    rst: &Rst,
    a: &[f64],
    b: &[f64],
    w: &[f64],
    k_global: f64,
    d_in: Option<&[f64]>,
) -> Result<(Vec<f64>, Vec<f64>)> {
    check_rst(rst)?;
    let (a, b, _) = check_model(a, b, &[1.0])?;
    if let Some(i) = w.iter().position(|x| !x.is_finite()) {
        return Err(OgaError::input_at("w", i, "setpoint is not finite"));
    }
    if !k_global.is_finite() {
        return Err(OgaError::input("k_global", "must be finite"));
    }
    if let Some(d) = d_in {
        if d.len() != w.len() {
            return Err(OgaError::input("d_in", format!("length {} differs from the setpoint's {}", d.len(), w.len())));
        }
        if let Some(i) = d.iter().position(|x| !x.is_finite()) {
            return Err(OgaError::input_at("d_in", i, "disturbance is not finite"));
        }
    }
    let n = w.len();
    let s0 = rst.s[0];
    let wat = |t: i64| -> f64 {
        if t < 0 || n == 0 {
            0.0
        } else if t as usize >= n {
            w[n - 1]
        } else {
            w[t as usize]
        }
    };
    let mut y = vec![0.0; n];
    let mut u = vec![0.0; n];
    let mut up = vec![0.0; n];
    for t in 0..n {
        let mut acc = 0.0;
        for (i, &bi) in b.iter().enumerate() {
            if t > i {
                acc += bi * up[t - 1 - i];
            }
        }
        for (i, &ai) in a.iter().enumerate().skip(1) {
            if t >= i {
                acc -= ai * y[t - i];
            }
        }
        y[t] = acc;
        let mut v = 0.0;
        for (m, &tm) in rst.t.iter().enumerate() {
            v += tm * wat(t as i64 + rst.t_first_power as i64 + m as i64);
        }
        for (i, &ri) in rst.r.iter().enumerate() {
            if t >= i {
                v -= ri * y[t - i];
            }
        }
        for (i, &si) in rst.s.iter().enumerate().skip(1) {
            if t >= i {
                v -= si * u[t - i];
            }
        }
        u[t] = v / s0;
        up[t] = k_global * u[t] + d_in.map_or(0.0, |d| d[t]);
    }
    Ok((y, u))
}

/// One row of [`lambda_sweep`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepRow {
    pub lam: f64,
    pub margins: Margins,
    /// Closed loop A·S + q⁻¹B·R stable.
    pub stable: bool,
    pub r1: f64,
    pub t1: f64,
}

/// Designs the GPC for each λ and returns the RST-loop margins (K^global = 1).
/// The thesis grid is λ ∈ [0.0001 : 0.0001 : 0.01] (Ch.4 §3.3.2); the best λ
/// by contour error needs the drive simulator and is not chosen here. A λ for
/// which the margins are undefined (unstable S) gets NaN margins.
#[allow(clippy::too_many_arguments)]
pub fn lambda_sweep(
    a: &[f64],
    b: &[f64],
    c: &[f64],
    n1: usize,
    n2: usize,
    nu: usize,
    lams: &[f64],
    dt: f64,
) -> Result<Vec<SweepRow>> {
    if lams.is_empty() {
        return Err(OgaError::input("lams", "empty list of λ values"));
    }
    let mut out = Vec::with_capacity(lams.len());
    for &lam in lams {
        let rst = design(a, b, c, n1, n2, nu, lam)?;
        let nan = Margins { gm_db: f64::NAN, pm_deg: f64::NAN, w_gm: f64::NAN, w_pm: f64::NAN };
        let m = match margins(&rst, a, b, dt, 1.0) {
            Ok(m) => m,
            Err(OgaError::Input { ref name, .. }) if name == "den" => nan,
            Err(e) => return Err(e),
        };
        let stable = linear::is_stable_poly(&closed_loop_poly(&rst, a, b, 1.0)?);
        let (r1, t1) = static_gains(&rst);
        out.push(SweepRow { lam, margins: m, stable, r1, t1 });
    }
    Ok(out)
}

/// Receding-horizon GPC move computed directly (free response by simulating
/// the model forward with u held): the reference the RST form must match.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
fn direct_move(
    a: &[f64],
    b: &[f64],
    y: &[f64],
    u: &[f64],
    t: usize,
    w: &dyn Fn(usize) -> f64,
    n1: usize,
    n2: usize,
    nu: usize,
    lam: f64,
) -> f64 {
    let horizon = n2 + 1;
    let mut yy: Vec<f64> = y[..t].to_vec();
    let mut uu: Vec<f64> = u[..t].to_vec();
    // y(t) is known at time t (computed from u up to t−1).
    yy.push(y[t]);
    let hold = if t > 0 { u[t - 1] } else { 0.0 };
    for _ in 0..horizon {
        uu.push(hold);
    }
    for s in t + 1..=t + n2 {
        let mut acc = 0.0;
        for (i, &bi) in b.iter().enumerate() {
            if s > i {
                acc += bi * uu[s - 1 - i];
            }
        }
        for (i, &ai) in a.iter().enumerate().skip(1) {
            if s >= i {
                acc -= ai * yy[s - i];
            }
        }
        yy.push(acc);
    }
    let at = linear::polymul(a, &[1.0, -1.0]);
    let g = series_div(b, &at, n2);
    let m = n2 - n1 + 1;
    let mut gm = DMatrix::<f64>::zeros(m, nu);
    let mut e = DVector::<f64>::zeros(m);
    for i in 0..m {
        let j = n1 + i;
        for l in 0..nu {
            if j > l {
                gm[(i, l)] = g[j - 1 - l];
            }
        }
        e[i] = w(t + j) - yy[t + j];
    }
    let mut h = gm.transpose() * &gm;
    for l in 0..nu {
        h[(l, l)] += lam;
    }
    let du = h.cholesky().unwrap().solve(&(gm.transpose() * e));
    hold + du[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    const A410: [f64; 5] = [1.0, -2.729, 2.444, -0.6697, -0.04502];
    const B410: [f64; 2] = [0.000224, -0.0001933];
    const R411: [f64; 4] = [90.8526, -160.3818, 67.1472, 4.2234];
    const S411: [f64; 4] = [1.0, -1.9246, 1.1778, -0.2262];
    const T411: [f64; 14] = [
        0.2534, 0.1279, 0.0346, -0.0475, -0.1162, -0.1712, -0.2124, -0.2404, -0.2558, -0.2596, -0.2531, -0.2373,
        -14.2170, 17.4360,
    ];

    fn c_table_4_5() -> Vec<f64> {
        linear::polymul(&linear::polymul(&[1.0, -1.0], &[1.0, -0.8]), &[1.0, -0.9])
    }

    fn max_rel_err(rst: &Rst) -> f64 {
        assert_eq!(rst.r.len(), 4);
        assert_eq!(rst.s.len(), 4);
        assert_eq!(rst.t.len(), 14);
        assert_eq!(rst.t_first_power, -1);
        let mut e: f64 = 0.0;
        for (x, p) in rst.r.iter().zip(R411.iter()) {
            e = e.max((x / p - 1.0).abs());
        }
        for (x, p) in rst.s.iter().zip(S411.iter()) {
            e = e.max((x / p - 1.0).abs());
        }
        for (x, p) in rst.t.iter().zip(T411.iter()) {
            e = e.max((x / p - 1.0).abs());
        }
        e
    }

    #[test]
    fn eq_4_11_from_eq_4_10_within_3_percent() {
        // (4.11) from (4.10) with Table 4.5 (N1 = 1, N2 = 12, Nu = 1, λ_Y = 0.0002).
        let rst = design(&A410, &B410, &c_table_4_5(), 1, 12, 1, 0.0002).unwrap();
        assert_eq!(rst.delta_cancelled, 1);
        let e = max_rel_err(&rst);
        assert!(e < 0.03, "max rel err {e}");
    }

    #[test]
    fn eq_4_11_with_exact_integrator_within_1_5_percent() {
        // (4.11) with (4.10)'s A given an exact integrator; R(1) = T(1) (thesis 1.8414).
        for w in [None, Some(&[0.0, 0.0, 0.0, 1.0][..])] {
            let a = linear::force_integrator(&A410, w).unwrap();
            let rst = design(&a, &B410, &c_table_4_5(), 1, 12, 1, 0.0002).unwrap();
            let e = max_rel_err(&rst);
            assert!(e < 0.015, "max rel err {e}");
            let (r1, t1) = static_gains(&rst);
            assert!((r1 - t1).abs() < 1e-9 * r1.abs());
            assert!((r1 - 1.8414).abs() < 0.01 * 1.8414, "R(1) = {r1}");
        }
    }

    #[test]
    fn nu_1_matches_carma_formula() {
        // DIGEST GPC fact: R = Σ k_j F′_j (C′ = E_j A + q⁻ʲ F′_j), T = C′ Σ k_j q^j,
        // k_j = s_j/(Σ s² + λ) with s_j the step response of q⁻¹B/A.
        let a = linear::force_integrator(&A410, None).unwrap();
        let cp = linear::polymul(&[1.0, -0.8], &[1.0, -0.9]);
        let lam = 0.0002;
        let rst = design(&a, &B410, &c_table_4_5(), 1, 12, 1, lam).unwrap();
        let mut qb = vec![0.0];
        qb.extend(B410);
        let s = linear::step_response(&qb, &a, 13).unwrap();
        let s = &s[1..];
        let ss: f64 = s.iter().map(|x| x * x).sum();
        let k: Vec<f64> = s.iter().map(|x| x / (ss + lam)).collect();
        let mut r = vec![0.0];
        for j in 1..=12 {
            let e = series_div(&cp, &a, j);
            let f = shifted_remainder(&cp, &e, &a, j);
            r = linear::polyadd(&r, &f.iter().map(|x| k[j - 1] * x).collect::<Vec<_>>());
        }
        for (x, y) in rst.r.iter().zip(r.iter()) {
            assert!((x - y).abs() < 1e-8 * y.abs().max(1.0), "{x} vs {y}");
        }
        let mut kp = vec![0.0; 12];
        for j in 1..=12 {
            kp[12 - j] = k[j - 1];
        }
        let t: Vec<f64> = linear::polymul(&cp, &kp).into_iter().rev().collect();
        for (x, y) in rst.t.iter().zip(t.iter()) {
            assert!((x - y).abs() < 1e-8 * y.abs().max(1.0), "{x} vs {y}");
        }
    }

    #[test]
    fn rst_equals_direct_receding_horizon_general() {
        // (4.7)–(4.9): the RST form gives the same move as minimising (4.7)
        // directly, for Nu > 1, N1 > 1 and a general C (noise-free plant = model).
        let a = [1.0, -1.5, 0.56];
        let b = [0.1, 0.05];
        for (c, n1, n2, nu, lam) in [
            (vec![1.0], 1usize, 10usize, 3usize, 0.01),
            (vec![1.0, -0.8], 2, 15, 4, 0.1),
            (vec![1.0, -1.7, 0.72], 1, 8, 2, 0.0),
        ] {
            let rst = design(&a, &b, &c, n1, n2, nu, lam).unwrap();
            // w = 0 for the first N2 samples, so that the look-ahead of T(q)
            // has nothing to anticipate before t = 0 (consistent rest).
            let w: Vec<f64> = (0..90).map(|t| if t < 20 { 0.0 } else { 1.0 + 0.1 * (t as f64 * 0.3).sin() }).collect();
            let (y, u) = simulate(&rst, &a, &b, &w, 1.0, None).unwrap();
            let wf = |t: usize| if t < w.len() { w[t] } else { w[w.len() - 1] };
            for t in [0usize, 6, 12, 25, 40, 60] {
                let ud = direct_move(&a, &b, &y, &u, t, &wf, n1, n2, nu, lam);
                assert!((ud - u[t]).abs() < 1e-8 * (1.0 + u[t].abs()), "t={t} c={c:?}: {ud} vs {}", u[t]);
            }
        }
    }

    #[test]
    fn zero_static_error_with_integrator() {
        // R(1) = T(1) ⇒ the step response of the RST loop settles at 1 (4.11).
        let a = linear::force_integrator(&A410, None).unwrap();
        let rst = design(&a, &B410, &c_table_4_5(), 1, 12, 1, 0.0002).unwrap();
        let (y, _) = simulate(&rst, &a, &B410, &vec![1.0; 3000], 1.0, None).unwrap();
        assert!((y[2999] - 1.0).abs() < 1e-6, "{}", y[2999]);
        assert!(linear::is_stable_poly(&closed_loop_poly(&rst, &a, &B410, 1.0).unwrap()));
        let m = margins(&rst, &a, &B410, 0.001, 1.0).unwrap();
        assert!(m.gm_db > 0.0 && m.pm_deg > 0.0, "{m:?}");
    }

    #[test]
    fn bad_input() {
        let c = c_table_4_5();
        assert!(design(&A410, &B410, &c, 5, 4, 1, 0.1).is_err());
        assert!(design(&A410, &B410, &c, 1, 12, 0, 0.1).is_err());
        assert!(design(&A410, &B410, &c, 1, 12, 1, -1.0).is_err());
        assert!(design(&A410, &B410, &c, 0, 12, 1, 0.1).is_err());
        assert!(design(&[], &B410, &c, 1, 12, 1, 0.1).is_err());
        assert!(design(&[0.0, 1.0], &B410, &c, 1, 12, 1, 0.1).is_err());
        assert!(design(&[1.0, -1.5], &B410, &c, 1, 12, 1, 0.1).is_err());
        assert!(design(&A410, &[0.0, 0.0], &c, 1, 12, 1, 0.1).is_err());
        assert!(design(&A410, &B410, &[1.0, -2.0], 1, 12, 1, 0.1).is_err());
        assert!(design(&A410, &B410, &c, 1, 12, 1, f64::NAN).is_err());
    }
}
