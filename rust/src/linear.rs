//! Linear discrete-time analysis of an axis loop: ARX identification, series
//! with the position integrator, time and frequency responses, gain and phase
//! margins, Black–Nichols data and the stability-limited gain K^P,max
//! (thesis Ch.3 §1.2, (2.28), (2.39), (3.1)–(3.3), Table 3.1).
//!
//! Convention (used by every function here and in `gpc`): a polynomial is a
//! coefficient vector in the backward shift q⁻¹, `p[i]` multiplying q⁻ⁱ; a
//! transfer function is `num/den` with `den[0] ≠ 0`, so it is always causal.
//! `den[0] = 0` is rejected as improper. Frequencies are in rad/s for a
//! sampling period `dt` in seconds: z = e^{jω·dt}, Nyquist at ω = π/dt.
//!
//! Margins are computed exactly rather than on a frequency grid: on the unit
//! circle, Im(N·conj D) = sin θ · P(cos θ) and |N|² − |D|² = Q(cos θ) with P, Q
//! ordinary polynomials (Chebyshev expansion), so the phase and gain
//! crossovers are the real roots of P and Q in [−1, 1]. The Nyquist frequency
//! (θ = π, where sin θ = 0) is tested explicitly, which is where the phase of
//! the position open loop (3.3) reaches −180°.

use nalgebra::{Complex, DMatrix, DVector};

use crate::errors::{OgaError, Result};

/// Poles closer than this to z = 1 are taken as the position integrator
/// (3.2) even when they lie just outside the unit circle: the published (3.3)
/// has its integrator pole at z ≈ 1.00037 only because its coefficients were
/// rounded to four significant digits.
pub const INTEGRATOR_TOL: f64 = 1e-3;

// ------------------------------------------------------------------ polynomials

/// Product of two polynomials in q⁻¹ (convolution).
pub fn polymul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// Sum of two polynomials in q⁻¹.
pub fn polyadd(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len().max(b.len())];
    for (i, &x) in a.iter().enumerate() {
        out[i] += x;
    }
    for (i, &x) in b.iter().enumerate() {
        out[i] += x;
    }
    out
}

/// Value of the polynomial at q⁻¹ = 1, i.e. its static gain contribution.
pub fn polyval_at_one(p: &[f64]) -> f64 {
    p.iter().sum()
}

/// Divides `p` by (1 − q⁻¹): returns (quotient, remainder = p(1)).
pub fn deflate_delta(p: &[f64]) -> (Vec<f64>, f64) {
    if p.is_empty() {
        return (Vec::new(), 0.0);
    }
    let mut q = Vec::with_capacity(p.len() - 1);
    let mut acc = 0.0;
    for &c in &p[..p.len() - 1] {
        acc += c;
        q.push(acc);
    }
    (q, acc + p[p.len() - 1])
}

/// Drops trailing exact zeros (highest powers of q⁻¹), keeping at least one.
fn trim(mut p: Vec<f64>) -> Vec<f64> {
    while p.len() > 1 && p[p.len() - 1] == 0.0 {
        p.pop();
    }
    p
}

/// Evaluates Σ p_i w^i at a complex point (w = z⁻¹).
fn eval_c(p: &[f64], w: Complex<f64>) -> Complex<f64> {
    let mut acc = Complex::new(0.0, 0.0);
    for &c in p.iter().rev() {
        acc = acc * w + c;
    }
    acc
}

// ------------------------------------------------------------------ validation

/// A polynomial's coefficients: at least one, all finite (`name` names the
/// argument in the error).
pub(crate) fn check_poly(name: &str, p: &[f64]) -> Result<()> {
    if p.is_empty() {
        return Err(OgaError::input(name, "empty coefficient list"));
    }
    if let Some(i) = p.iter().position(|x| !x.is_finite()) {
        return Err(OgaError::input_at(name, i, "coefficient is not finite"));
    }
    Ok(())
}

/// Validates a transfer function and returns it normalised to den[0] = 1.
pub fn normalize_tf(num: &[f64], den: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    check_poly("num", num)?;
    check_poly("den", den)?;
    let d0 = den[0];
    if d0 == 0.0 {
        return Err(OgaError::input(
            "den",
            "den[0] = 0: the model is improper (not causal) in q^-1; the leading denominator coefficient must be nonzero",
        ));
    }
    if num.iter().all(|&x| x == 0.0) {
        return Err(OgaError::input("num", "the numerator is identically zero"));
    }
    let n = trim(num.iter().map(|x| x / d0).collect());
    let d = trim(den.iter().map(|x| x / d0).collect());
    Ok((n, d))
}

fn check_dt(dt: f64) -> Result<()> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(OgaError::input("dt", format!("sampling period must be finite and > 0 s, got {dt}")));
    }
    Ok(())
}

// ------------------------------------------------------------------ models

/// Series connection num1/den1 · num2/den2.
pub fn series(num1: &[f64], den1: &[f64], num2: &[f64], den2: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let (n1, d1) = normalize_tf(num1, den1)?;
    let (n2, d2) = normalize_tf(num2, den2)?;
    Ok((polymul(&n1, &n2), polymul(&d1, &d2)))
}

/// Series with the position integrator (3.2), `te/(1 − q⁻¹)`: turns a velocity
/// loop (3.1) (output in the velocity unit) into the position open loop (3.3)
/// (output in the velocity unit × s). `te` is the sampling period in s.
pub fn with_integrator(num: &[f64], den: &[f64], te: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    check_dt(te).map_err(|_| OgaError::input("te", format!("integrator period must be finite and > 0 s, got {te}")))?;
    series(num, den, &[te], &[1.0, -1.0])
}

/// Output of num/den driven by `u` from rest (difference equation).
pub fn lsim(num: &[f64], den: &[f64], u: &[f64]) -> Result<Vec<f64>> {
    let (n, d) = normalize_tf(num, den)?;
    if let Some(i) = u.iter().position(|x| !x.is_finite()) {
        return Err(OgaError::input_at("u", i, "input is not finite"));
    }
    Ok(filter(&n, &d, u))
}

/// Unchecked difference equation, den[0] = 1.
pub(crate) fn filter(n: &[f64], d: &[f64], u: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; u.len()];
    for t in 0..u.len() {
        let mut acc = 0.0;
        for (i, &b) in n.iter().enumerate() {
            if i > t {
                break;
            }
            acc += b * u[t - i];
        }
        for (i, &a) in d.iter().enumerate().skip(1) {
            if i > t {
                break;
            }
            acc -= a * y[t - i];
        }
        y[t] = acc;
    }
    y
}

/// Unit-step response, samples 0..n (step applied at sample 0).
pub fn step_response(num: &[f64], den: &[f64], n: usize) -> Result<Vec<f64>> {
    lsim(num, den, &vec![1.0; n])
}

/// Unit-impulse response, samples 0..n.
pub fn impulse_response(num: &[f64], den: &[f64], n: usize) -> Result<Vec<f64>> {
    let mut u = vec![0.0; n];
    if n > 0 {
        u[0] = 1.0;
    }
    lsim(num, den, &u)
}

/// Frequency response G(e^{jω·dt}) at the angular frequencies `w` (rad/s).
pub fn freqresp(num: &[f64], den: &[f64], dt: f64, w: &[f64]) -> Result<Vec<Complex<f64>>> {
    let (n, d) = normalize_tf(num, den)?;
    check_dt(dt)?;
    if let Some(i) = w.iter().position(|x| !x.is_finite() || *x < 0.0) {
        return Err(OgaError::input_at("w", i, "frequency must be finite and >= 0 rad/s"));
    }
    Ok(w.iter()
        .map(|&om| {
            let zi = Complex::from_polar(1.0, -om * dt);
            eval_c(&n, zi) / eval_c(&d, zi)
        })
        .collect())
}

/// Black–Nichols data at the frequencies `w` (rad/s): (phase in degrees,
/// unwrapped along `w` and shifted so that the first point lies in (−360, 0],
/// gain in dB).
pub fn nichols(num: &[f64], den: &[f64], dt: f64, w: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let h = freqresp(num, den, dt, w)?;
    let mut phase = Vec::with_capacity(h.len());
    let mut gain = Vec::with_capacity(h.len());
    let mut prev = 0.0f64;
    for (i, z) in h.iter().enumerate() {
        let mut p = z.arg().to_degrees();
        if i == 0 {
            while p > 0.0 {
                p -= 360.0;
            }
            while p <= -360.0 {
                p += 360.0;
            }
        } else {
            p += 360.0 * ((prev - p) / 360.0).round();
        }
        prev = p;
        phase.push(p);
        gain.push(20.0 * z.norm().log10());
    }
    Ok((phase, gain))
}

// ------------------------------------------------------------------ poles and stability

/// Roots in z of the polynomial Σ p_i z⁻ⁱ (p[0] ≠ 0), i.e. the poles when `p`
/// is a denominator. Companion-matrix eigenvalues.
pub fn roots(p: &[f64]) -> Result<Vec<Complex<f64>>> {
    check_poly("polynomial", p)?;
    if p[0] == 0.0 {
        return Err(OgaError::input("polynomial", "leading coefficient (of q^0) is zero"));
    }
    let p = trim(p.to_vec());
    let n = p.len() - 1;
    if n == 0 {
        return Ok(Vec::new());
    }
    let mut m = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        m[(0, j)] = -p[j + 1] / p[0];
    }
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    Ok(m.complex_eigenvalues().iter().copied().collect())
}

/// Poles of num/den (roots of den in z).
pub fn poles(den: &[f64]) -> Result<Vec<Complex<f64>>> {
    roots(den).map_err(|e| match e {
        OgaError::Input { message, sample, .. } => OgaError::Input { name: "den".into(), sample, message },
        other => other,
    })
}

/// True when every root of Σ p_i z⁻ⁱ lies strictly inside the unit circle.
/// Schur–Cohn (Jury) step-down recursion: exact, no root finding.
pub fn is_stable_poly(p: &[f64]) -> bool {
    if p.is_empty() || p[0] == 0.0 || p.iter().any(|x| !x.is_finite()) {
        return false;
    }
    let mut a: Vec<f64> = trim(p.iter().map(|x| x / p[0]).collect());
    while a.len() > 1 {
        let m = a.len() - 1;
        let k = a[m];
        if k.abs() >= 1.0 {
            return false;
        }
        let den = 1.0 - k * k;
        let next: Vec<f64> = (0..m).map(|i| (a[i] - k * a[m - i]) / den).collect();
        a = next;
    }
    true
}

/// Characteristic polynomial of the unity negative feedback loop around
/// k·num/den: den + k·num.
pub fn closed_loop_den(num: &[f64], den: &[f64], k: f64) -> Vec<f64> {
    let kn: Vec<f64> = num.iter().map(|x| k * x).collect();
    polyadd(den, &kn)
}

/// True when the loop closed around k·num/den is stable.
pub fn closed_loop_stable(num: &[f64], den: &[f64], k: f64) -> Result<bool> {
    let (n, d) = normalize_tf(num, den)?;
    Ok(is_stable_poly(&closed_loop_den(&n, &d, k)))
}

/// Rejects open loops for which the classical margins are not meaningful:
/// a pole outside (or on) the unit circle other than an integrator at z = 1.
pub fn check_open_loop_for_margins(den: &[f64]) -> Result<()> {
    for p in poles(den)? {
        let r = p.norm();
        if r >= 1.0 - 1e-12 && (p - 1.0).norm() > INTEGRATOR_TOL {
            return Err(OgaError::input(
                "den",
                format!(
                    "open loop has a pole at z = {:.6}{:+.6}j (|z| = {:.6}) on or outside the unit circle; \
                     gain and phase margins are only meaningful for a stable open loop (integrators at z = 1 allowed)",
                    p.re, p.im, r
                ),
            ));
        }
    }
    Ok(())
}

/// Least-squares adjustment of a denominator so that it has an exact
/// integrator, den(1) = 0, keeping den[0]: the smallest weighted change
/// δ_i = −den(1)·w_i/Σw over the coefficients q⁻¹…q⁻ⁿ. Equal weights (the
/// default) are the same as factoring out (1 − q⁻¹) by least squares; weight
/// only the last coefficient to rescale it. Printed models such as (4.10)
/// lose their integrator in the rounding of their coefficients.
pub fn force_integrator(den: &[f64], weights: Option<&[f64]>) -> Result<Vec<f64>> {
    check_poly("den", den)?;
    if den.len() < 2 {
        return Err(OgaError::input("den", "a constant denominator cannot hold an integrator"));
    }
    let n = den.len() - 1;
    let w: Vec<f64> = match weights {
        Some(w) => {
            if w.len() != n {
                return Err(OgaError::input(
                    "weights",
                    format!("need {n} weights (one per coefficient q^-1..q^-{n}), got {}", w.len()),
                ));
            }
            if w.iter().any(|x| !x.is_finite() || *x < 0.0) || w.iter().sum::<f64>() <= 0.0 {
                return Err(OgaError::input("weights", "weights must be finite, >= 0 and not all zero"));
            }
            w.to_vec()
        }
        None => vec![1.0; n],
    };
    let ws: f64 = w.iter().sum();
    let d1 = polyval_at_one(den);
    let mut out = den.to_vec();
    for i in 0..n {
        out[i + 1] -= d1 * w[i] / ws;
    }
    Ok(out)
}

// ------------------------------------------------------------------ exact crossovers

/// Power-basis coefficients (ascending in x) of T_m and U_m, m = 0..=deg.
fn chebyshev_tables(deg: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut t = vec![vec![1.0], vec![0.0, 1.0]];
    let mut u = vec![vec![1.0], vec![0.0, 2.0]];
    for m in 2..=deg.max(1) {
        let next = |tab: &Vec<Vec<f64>>| {
            let mut p = vec![0.0; m + 1];
            for (i, c) in tab[m - 1].iter().enumerate() {
                p[i + 1] += 2.0 * c;
            }
            for (i, c) in tab[m - 2].iter().enumerate() {
                p[i] -= c;
            }
            p
        };
        let tn = next(&t);
        let un = next(&u);
        t.push(tn);
        u.push(un);
    }
    (t, u)
}

/// Correlation c_m = Σ_k a_k b_{k−m}, returned with offset: index m + (len(b) − 1).
fn xcorr(a: &[f64], b: &[f64]) -> Vec<f64> {
    let off = b.len() - 1;
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (k, &x) in a.iter().enumerate() {
        for (l, &y) in b.iter().enumerate() {
            c[k + off - l] += x * y;
        }
    }
    c
}

/// Precomputed trigonometric data of a loop num/den on the unit circle.
struct Circle {
    n: Vec<f64>,
    d: Vec<f64>,
    /// sin-series coefficients of Im(N·conj D): Im = Σ_{m≥1} s_m sin mθ.
    im_sin: Vec<f64>,
    /// cos-series of |N|² and |D|²: Σ_m a_m cos mθ.
    n2_cos: Vec<f64>,
    d2_cos: Vec<f64>,
    tcheb: Vec<Vec<f64>>,
    ucheb: Vec<Vec<f64>>,
}

impl Circle {
    fn new(n: &[f64], d: &[f64]) -> Self {
        let c = xcorr(n, d);
        let off = d.len() - 1;
        let mmax = (n.len() - 1).max(d.len() - 1);
        let get = |m: isize| -> f64 {
            let i = m + off as isize;
            if i < 0 || i as usize >= c.len() {
                0.0
            } else {
                c[i as usize]
            }
        };
        let mut im_sin = vec![0.0; mmax + 1];
        for (m, v) in im_sin.iter_mut().enumerate().skip(1) {
            *v = -(get(m as isize) - get(-(m as isize)));
        }
        let auto = |p: &[f64]| {
            let mut a = vec![0.0; mmax + 1];
            for m in 0..p.len() {
                let r: f64 = (0..p.len() - m).map(|k| p[k] * p[k + m]).sum();
                a[m] = if m == 0 { r } else { 2.0 * r };
            }
            a
        };
        let (tcheb, ucheb) = chebyshev_tables(mmax);
        Circle { n: n.to_vec(), d: d.to_vec(), im_sin, n2_cos: auto(n), d2_cos: auto(d), tcheb, ucheb }
    }

    fn at(&self, theta: f64) -> Complex<f64> {
        let w = Complex::from_polar(1.0, -theta);
        eval_c(&self.n, w) / eval_c(&self.d, w)
    }

    /// Interior phase-crossing candidates θ ∈ (0, π) (Im L = 0), plus θ = π.
    fn real_axis_crossings(&self) -> Vec<f64> {
        // Im = sin θ · Σ_{m≥1} s_m U_{m−1}(x)
        let mut p = vec![0.0; self.im_sin.len().max(1)];
        for m in 1..self.im_sin.len() {
            for (i, c) in self.ucheb[m - 1].iter().enumerate() {
                p[i] += self.im_sin[m] * c;
            }
        }
        let mut out: Vec<f64> = real_roots_in(&p, -1.0, 1.0)
            .into_iter()
            .filter(|x| *x > -1.0 && *x < 1.0)
            .map(|x| self.polish(x.acos(), |th| self.im_and_deriv(th)))
            .filter(|th| *th > 0.0 && *th < std::f64::consts::PI)
            .collect();
        out.push(std::f64::consts::PI);
        out.sort_by(|a, b| a.partial_cmp(b).unwrap());
        out.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        out
    }

    /// Gain crossings θ ∈ (0, π] of k·L (|k·N| = |D|).
    fn gain_crossings(&self, k: f64) -> Vec<f64> {
        let k2 = k * k;
        let deg = self.n2_cos.len();
        let mut q = vec![0.0; deg];
        for m in 0..deg {
            let a = k2 * self.n2_cos[m] - self.d2_cos[m];
            for (i, c) in self.tcheb[m].iter().enumerate() {
                q[i] += a * c;
            }
        }
        let f = |th: f64| {
            let (mut v, mut dv) = (0.0, 0.0);
            for m in 0..deg {
                let a = k2 * self.n2_cos[m] - self.d2_cos[m];
                let mf = m as f64;
                v += a * (mf * th).cos();
                dv -= a * mf * (mf * th).sin();
            }
            (v, dv)
        };
        let mut out: Vec<f64> = real_roots_in(&q, -1.0, 1.0)
            .into_iter()
            .map(|x| self.polish(x.clamp(-1.0, 1.0).acos(), f))
            .filter(|th| *th > 0.0 && *th <= std::f64::consts::PI)
            .collect();
        out.sort_by(|a, b| a.partial_cmp(b).unwrap());
        out.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        out
    }

    fn im_and_deriv(&self, th: f64) -> (f64, f64) {
        let (mut v, mut dv) = (0.0, 0.0);
        for (m, &s) in self.im_sin.iter().enumerate().skip(1) {
            let mf = m as f64;
            v += s * (mf * th).sin();
            dv += s * mf * (mf * th).cos();
        }
        (v, dv)
    }

    /// A few Newton steps in θ (acos loses precision near x = ±1); a step is
    /// kept only if it reduces |f|.
    fn polish(&self, mut th: f64, f: impl Fn(f64) -> (f64, f64)) -> f64 {
        for _ in 0..4 {
            let (v, dv) = f(th);
            if dv == 0.0 || v == 0.0 {
                break;
            }
            let cand = (th - v / dv).clamp(0.0, std::f64::consts::PI);
            if f(cand).0.abs() < v.abs() {
                th = cand;
            } else {
                break;
            }
        }
        th
    }
}

fn peval(p: &[f64], x: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &c| acc * x + c)
}

/// Real roots in [a, b] of the power-basis polynomial p (ascending in x):
/// the roots of p′ split [a, b] into monotone pieces, each bracketed root is
/// then found by bisection; tangent (double) roots are caught at the
/// critical points.
fn real_roots_in(p: &[f64], a: f64, b: f64) -> Vec<f64> {
    let scale: f64 = p.iter().map(|c| c.abs()).fold(0.0, f64::max);
    if scale == 0.0 {
        return Vec::new();
    }
    let mut q: Vec<f64> = p.iter().map(|c| c / scale).collect();
    while q.len() > 1 && q[q.len() - 1].abs() < 1e-14 {
        q.pop();
    }
    let deg = q.len() - 1;
    if deg == 0 {
        return Vec::new();
    }
    if deg == 1 {
        let r = -q[0] / q[1];
        return if r >= a && r <= b { vec![r] } else { Vec::new() };
    }
    let dq: Vec<f64> = (1..q.len()).map(|i| i as f64 * q[i]).collect();
    let crit = real_roots_in(&dq, a, b);
    let tol = 1e-12 * q.iter().map(|c| c.abs()).sum::<f64>();
    let mut pts = vec![a];
    pts.extend(crit.iter().copied().filter(|c| *c > a && *c < b));
    pts.push(b);
    let mut out = Vec::new();
    for w in pts.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let (mut flo, fhi) = (peval(&q, lo), peval(&q, hi));
        if flo == 0.0 {
            out.push(lo);
            continue;
        }
        if fhi == 0.0 {
            out.push(hi);
            continue;
        }
        if flo.signum() == fhi.signum() {
            continue;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            let fm = peval(&q, mid);
            if fm == 0.0 {
                lo = mid;
                hi = mid;
                break;
            }
            if fm.signum() == flo.signum() {
                lo = mid;
                flo = fm;
            } else {
                hi = mid;
            }
        }
        out.push(0.5 * (lo + hi));
    }
    for &c in &crit {
        if c > a && c < b && peval(&q, c).abs() <= tol {
            out.push(c);
        }
    }
    out.sort_by(|x, y| x.partial_cmp(y).unwrap());
    out.dedup_by(|x, y| (*x - *y).abs() < 1e-10);
    out
}

// ------------------------------------------------------------------ margins

/// Gain and phase margins of a loop (python-control's `margin` convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Gain margin in dB (+∞ when the phase never reaches −180°).
    pub gm_db: f64,
    /// Phase margin in degrees, in [−180, 180) (+∞ when |L| never crosses 1).
    pub pm_deg: f64,
    /// Phase-crossover frequency (rad/s) where the gain margin is read (NaN if none).
    pub w_gm: f64,
    /// Gain-crossover frequency (rad/s) where the phase margin is read (NaN if none).
    pub w_pm: f64,
}

/// Frequency-independent part of the margin computation for a loop num/den;
/// the loop gain k enters only through |k·L| = 1 and the gain margin.
struct MarginData {
    circle: Circle,
    /// Phase crossovers (θ, |L(θ)|) with L real and negative.
    phase_x: Vec<(f64, f64)>,
}

impl MarginData {
    fn new(n: &[f64], d: &[f64]) -> Self {
        let circle = Circle::new(n, d);
        let mut phase_x = Vec::new();
        for th in circle.real_axis_crossings() {
            let l = circle.at(th);
            if l.re < 0.0 && l.norm().is_finite() {
                phase_x.push((th, l.norm()));
            }
        }
        MarginData { circle, phase_x }
    }

    fn margins(&self, k: f64, dt: f64) -> Margins {
        // Gain margin: among the −180° crossings, the one nearest 0 dB.
        let (mut gm_db, mut w_gm) = (f64::INFINITY, f64::NAN);
        let mut best = f64::INFINITY;
        for &(th, mag) in &self.phase_x {
            let g = -20.0 * (k * mag).log10();
            if g.abs() < best {
                best = g.abs();
                gm_db = g;
                w_gm = th / dt;
            }
        }
        // Phase margin: among the |kL| = 1 crossings, the smallest in magnitude.
        let (mut pm_deg, mut w_pm) = (f64::INFINITY, f64::NAN);
        for th in self.circle.gain_crossings(k) {
            let l = self.circle.at(th);
            let pm = (l.arg().to_degrees()).rem_euclid(360.0) - 180.0;
            if pm.abs() < pm_deg.abs() {
                pm_deg = pm;
                w_pm = th / dt;
            }
        }
        Margins { gm_db, pm_deg, w_gm, w_pm }
    }
}

/// Gain and phase margins of the loop num/den sampled at `dt` s. Rejects
/// loops with poles outside the unit circle (an integrator at z = 1, within
/// [`INTEGRATOR_TOL`], is allowed).
pub fn margin(num: &[f64], den: &[f64], dt: f64) -> Result<Margins> {
    let (n, d) = normalize_tf(num, den)?;
    check_dt(dt)?;
    check_open_loop_for_margins(&d)?;
    Ok(MarginData::new(&n, &d).margins(1.0, dt))
}

/// Which criterion of (2.28) limits the gain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    GainMargin,
    PhaseMargin,
    Stability,
}

impl Binding {
    pub fn as_str(&self) -> &'static str {
        match self {
            Binding::GainMargin => "gain margin",
            Binding::PhaseMargin => "phase margin",
            Binding::Stability => "closed-loop stability",
        }
    }
}

/// Result of [`max_gain`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaxGain {
    /// Largest multiple of `step` meeting the criteria (every smaller multiple does too).
    pub k_max: f64,
    /// The exact bound: sup of the admissible gains, to ~1e-12 relative.
    pub k_exact: f64,
    /// Margins of the loop at `k_max`.
    pub at_k_max: Margins,
    /// The criterion that fails just above `k_exact`.
    pub binding: Binding,
}

/// K^P,max (2.39): the largest gain K on the grid step, 2·step, … such that
/// the loop K·scale·num/den is closed-loop stable with GM ≥ `gm_db` and
/// PM ≥ `pm_deg` (2.28) for it and every smaller grid gain. With K^P in
/// m/min/mm, `scale` = 1000/60 gives the loop gain in 1/s. Also returns the
/// exact bound (bisection between the last passing and first failing grid
/// gains).
pub fn max_gain(num: &[f64], den: &[f64], dt: f64, gm_db: f64, pm_deg: f64, scale: f64, step: f64) -> Result<MaxGain> {
    let (n, d) = normalize_tf(num, den)?;
    check_dt(dt)?;
    if !gm_db.is_finite() {
        return Err(OgaError::input("gm_db", "required gain margin must be finite"));
    }
    if !pm_deg.is_finite() {
        return Err(OgaError::input("pm_deg", "required phase margin must be finite"));
    }
    if !(scale.is_finite() && scale > 0.0) {
        return Err(OgaError::input("scale", format!("must be finite and > 0, got {scale}")));
    }
    if !(step.is_finite() && step > 0.0) {
        return Err(OgaError::input("step", format!("grid step must be finite and > 0, got {step}")));
    }
    check_open_loop_for_margins(&d)?;
    let data = MarginData::new(&n, &d);
    let check = |k: f64| -> (Option<Binding>, Margins) {
        let kk = k * scale;
        let m = data.margins(kk, dt);
        let fail = if !is_stable_poly(&closed_loop_den(&n, &d, kk)) {
            Some(Binding::Stability)
        } else if m.gm_db < gm_db {
            Some(Binding::GainMargin)
        } else if m.pm_deg < pm_deg {
            Some(Binding::PhaseMargin)
        } else {
            None
        };
        (fail, m)
    };
    const MAX_GRID: usize = 1_000_000;
    let mut last_pass = 0usize;
    let mut at_k_max = Margins { gm_db: f64::INFINITY, pm_deg: f64::INFINITY, w_gm: f64::NAN, w_pm: f64::NAN };
    let mut first_fail = None;
    for i in 1..=MAX_GRID {
        let (fail, m) = check(i as f64 * step);
        if fail.is_some() {
            first_fail = Some(i);
            break;
        }
        last_pass = i;
        at_k_max = m;
    }
    let Some(i_fail) = first_fail else {
        return Err(OgaError::input(
            "num",
            format!(
                "the criteria hold up to K = {} (grid limit); the loop has no finite K^P,max",
                MAX_GRID as f64 * step
            ),
        ));
    };
    let (mut lo, mut hi) = (last_pass as f64 * step, i_fail as f64 * step);
    let mut binding = check(hi).0.unwrap();
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi || hi - lo <= 1e-13 * hi {
            break;
        }
        match check(mid).0 {
            Some(b) => {
                hi = mid;
                binding = b;
            }
            None => lo = mid,
        }
    }
    if last_pass == 0 {
        at_k_max = Margins { gm_db: f64::INFINITY, pm_deg: f64::INFINITY, w_gm: f64::NAN, w_pm: f64::NAN };
    }
    Ok(MaxGain { k_max: last_pass as f64 * step, k_exact: lo, at_k_max, binding })
}

// ------------------------------------------------------------------ identification

/// Least-squares ARX identification (MATLAB `arx([na nb nk])` convention):
/// A(q⁻¹) y(t) = B(q⁻¹) u(t − delay) + e(t), A = 1 + a_1 q⁻¹ + … + a_na q⁻ⁿᵃ,
/// B = b_0 + … + b_{nb−1} q⁻⁽ⁿᵇ⁻¹⁾. Returns (num, den) in q⁻¹ with the delay in
/// num's leading zeros (num has `delay + nb` coefficients) and den[0] = 1.
/// The regression uses the samples t ≥ max(na, delay + nb − 1) (no assumption
/// on the data before the record).
pub fn identify_arx(u: &[f64], y: &[f64], na: usize, nb: usize, delay: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    if u.is_empty() {
        return Err(OgaError::input("u", "empty input record"));
    }
    if y.is_empty() {
        return Err(OgaError::input("y", "empty output record"));
    }
    if u.len() != y.len() {
        return Err(OgaError::input("y", format!("length {} differs from the input's {}", y.len(), u.len())));
    }
    if let Some(i) = u.iter().position(|x| !x.is_finite()) {
        return Err(OgaError::input_at("u", i, "input is not finite"));
    }
    if let Some(i) = y.iter().position(|x| !x.is_finite()) {
        return Err(OgaError::input_at("y", i, "output is not finite"));
    }
    if nb == 0 {
        return Err(OgaError::input("nb", "need at least one numerator coefficient (nb >= 1)"));
    }
    let np = na + nb;
    let t0 = na.max(delay + nb - 1);
    let rows = u.len().saturating_sub(t0);
    if rows < np {
        return Err(OgaError::input(
            "na/nb",
            format!(
                "orders larger than the data allow: na = {na}, nb = {nb}, delay = {delay} need at least {} samples \
                 ({np} parameters, regression from sample {t0}), the record has {}",
                t0 + np,
                u.len()
            ),
        ));
    }
    let mut phi = DMatrix::<f64>::zeros(rows, np);
    let mut rhs = DVector::<f64>::zeros(rows);
    for r in 0..rows {
        let t = t0 + r;
        for i in 0..na {
            phi[(r, i)] = -y[t - 1 - i];
        }
        for j in 0..nb {
            phi[(r, na + j)] = u[t - delay - j];
        }
        rhs[r] = y[t];
    }
    // Column scaling keeps the rank test independent of the signal units.
    let mut colscale = vec![1.0; np];
    for (j, s) in colscale.iter_mut().enumerate() {
        let nrm = phi.column(j).norm();
        if nrm > 0.0 {
            *s = nrm;
        }
    }
    for (j, &s) in colscale.iter().enumerate() {
        phi.column_mut(j).scale_mut(1.0 / s);
    }
    let svd = phi.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smax <= 0.0 || smax.is_nan() || smin <= 1e-10 * smax {
        return Err(OgaError::input(
            "u",
            format!(
                "the regressors are linearly dependent (condition {:.3e}): the input does not excite \
                 na = {na}, nb = {nb}, or the orders exceed the system's",
                if smin > 0.0 { smax / smin } else { f64::INFINITY }
            ),
        ));
    }
    let theta = svd.solve(&rhs, 0.0).map_err(|m| OgaError::input("u", format!("least squares failed: {m}")))?;
    let mut den = vec![1.0];
    den.extend((0..na).map(|i| theta[i] / colscale[i]));
    let mut num = vec![0.0; delay];
    num.extend((0..nb).map(|j| theta[na + j] / colscale[na + j]));
    Ok((num, den))
}

// ------------------------------------------------------------------ tests

#[cfg(test)]
mod tests {
    use super::*;

    const V31_NUM: [f64; 3] = [0.0, 1.16, -0.3656];
    const V31_DEN: [f64; 4] = [1.0, -0.4007, 0.1411, 0.05416];
    const P33_NUM: [f64; 3] = [0.0, 0.00696, -0.002193];
    const P33_DEN: [f64; 5] = [1.0, -1.401, 0.5418, -0.08693, -0.05416];
    const SCALE: f64 = 1000.0 / 60.0;

    #[test]
    fn eq_3_1_with_3_2_gives_3_3() {
        // (3.1) in series with (3.2) (Te = 0.006 s) reproduces (3.3) to the
        // rounding of the printed coefficients (half a unit of the last digit
        // of (3.3), plus the propagated rounding of (3.1)).
        let (n, d) = with_integrator(&V31_NUM, &V31_DEN, 0.006).unwrap();
        assert_eq!(n.len(), 3);
        assert_eq!(d.len(), 5);
        let ulp_out_n = [0.0, 0.5e-5, 0.5e-6];
        let ulp_out_d = [0.0, 0.5e-3, 0.5e-4, 0.5e-5, 0.5e-5];
        let prop_d = [0.0, 0.5e-4, 1.0e-4, 0.5e-4 + 0.5e-5, 0.5e-5];
        for i in 0..3 {
            assert!((n[i] - P33_NUM[i]).abs() <= ulp_out_n[i] + 0.006 * 0.5e-4 + 1e-15, "num[{i}] {}", n[i]);
        }
        for i in 0..5 {
            assert!((d[i] - P33_DEN[i]).abs() <= ulp_out_d[i] + prop_d[i] + 1e-15, "den[{i}] {}", d[i]);
        }
    }

    #[test]
    fn eq_3_3_phase_crossing_at_nyquist() {
        // DIGEST: for (3.3) the phase reaches −180° at Nyquist, |G| = −50.24 dB.
        let m = margin(&P33_NUM, &P33_DEN, 0.006).unwrap();
        assert!((m.w_gm - std::f64::consts::PI / 0.006).abs() < 1e-9, "w_gm {}", m.w_gm);
        assert!((m.gm_db - 50.24).abs() < 0.01, "gm {}", m.gm_db);
    }

    #[test]
    fn table_3_1_kp_max_y_from_eq_3_3() {
        // Table 3.1: K_Y^P,max = 3.4 from (3.3) and (2.28); exact bound ≈ 3.47.
        let r = max_gain(&P33_NUM, &P33_DEN, 0.006, 15.0, 70.0, SCALE, 0.1).unwrap();
        assert!((r.k_max - 3.4).abs() < 1e-9, "{r:?}");
        assert!((r.k_exact - 3.47).abs() < 0.005, "{r:?}");
        assert_eq!(r.binding, Binding::GainMargin);
        assert!((r.at_k_max.pm_deg - 88.0).abs() < 1.5, "{r:?}");
        let m34 = MarginData::new(&P33_NUM, &P33_DEN).margins(3.4 * SCALE, 0.006);
        let m35 = MarginData::new(&P33_NUM, &P33_DEN).margins(3.5 * SCALE, 0.006);
        assert!(m34.gm_db >= 15.0 && m35.gm_db < 15.0);
    }

    #[test]
    fn margins_of_known_loop() {
        // Discrete integrator with gain: L = k q^-1/(1 − q^-1). |L| = 1 at
        // 2 sin(θ/2) = k; phase = −90° − θ/2 + … → PM = 90° − θ/2 exactly.
        let k = 0.5;
        let m = margin(&[0.0, k], &[1.0, -1.0], 1.0).unwrap();
        let th = 2.0 * (k / 2.0f64).asin();
        assert!((m.w_pm - th).abs() < 1e-12);
        assert!((m.pm_deg - (90.0 - th.to_degrees() / 2.0)).abs() < 1e-9);
        // phase −180° at Nyquist, |L(−1)| = k/2 → GM = −20 log10(k/2)
        assert!((m.gm_db + 20.0 * (k / 2.0f64).log10()).abs() < 1e-12);
    }

    #[test]
    fn stability_and_bad_input() {
        assert!(is_stable_poly(&[1.0, -0.5]));
        assert!(!is_stable_poly(&[1.0, -1.0]));
        assert!(!is_stable_poly(&[1.0, -2.5, 1.0]));
        assert!(margin(&[1.0], &[1.0, -1.5], 1.0).is_err());
        assert!(margin(&[1.0], &[0.0, 1.0], 1.0).is_err());
        assert!(margin(&[], &[1.0], 1.0).is_err());
        assert!(margin(&[1.0], &[1.0, f64::NAN], 1.0).is_err());
        assert!(identify_arx(&[], &[], 1, 1, 1).is_err());
        assert!(identify_arx(&[1.0; 5], &[1.0; 5], 3, 2, 1).is_err());
    }

    fn prbs(n: usize) -> Vec<f64> {
        let mut s: u32 = 0xACE1;
        (0..n)
            .map(|_| {
                let bit = (s ^ (s >> 2) ^ (s >> 3) ^ (s >> 5)) & 1;
                s = (s >> 1) | (bit << 15);
                if s & 1 == 1 {
                    1.0
                } else {
                    -1.0
                }
            })
            .collect()
    }

    #[test]
    fn arx_recovers_third_order_exactly() {
        // ARX identification (Ch.3 §1.2) recovers a known 3rd-order model from
        // noise-free data.
        let num = [0.0, 0.0, 0.5, -0.2];
        let den = [1.0, -1.2, 0.5, -0.08];
        let u = prbs(400);
        let y = lsim(&num, &den, &u).unwrap();
        let (n, d) = identify_arx(&u, &y, 3, 2, 2).unwrap();
        for (a, b) in n.iter().zip(num.iter()) {
            assert!((a - b).abs() < 1e-10);
        }
        for (a, b) in d.iter().zip(den.iter()) {
            assert!((a - b).abs() < 1e-10);
        }
    }

    #[test]
    fn arx_recovers_eq_3_1_from_its_step() {
        // (3.1) identified back from its own step response (half of V^max = 15 m/min).
        let u = vec![15.0; 200];
        let y = lsim(&V31_NUM, &V31_DEN, &u).unwrap();
        let mut u0 = vec![0.0; 10];
        u0.extend(&u);
        let mut y0 = vec![0.0; 10];
        y0.extend(&y);
        let (n, d) = identify_arx(&u0, &y0, 3, 2, 1).unwrap();
        for (a, b) in n.iter().zip(V31_NUM.iter()) {
            assert!((a - b).abs() < 1e-9, "{n:?}");
        }
        for (a, b) in d.iter().zip(V31_DEN.iter()) {
            assert!((a - b).abs() < 1e-9, "{d:?}");
        }
    }

    #[test]
    fn force_integrator_ls() {
        let d = force_integrator(&[1.0, -2.729, 2.444, -0.6697, -0.04502], None).unwrap();
        assert!(polyval_at_one(&d).abs() < 1e-15);
        let (q, rem) = deflate_delta(&d);
        assert!(rem.abs() < 1e-15 && q.len() == 4);
    }
}
