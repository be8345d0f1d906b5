//! The backward differences of (2.30): the velocity, acceleration and jerk
//! that sampled positions x_k (period T_e) show, v_k = Δx_k/T_e,
//! a_k = Δ²x_k/T_e², j_k = Δ³x_k/T_e³. Every check of sampled setpoints or
//! responses against V^max, A^max, J^max (Table 2.2) computes them here.

/// Δx_k, Δ²x_k, Δ³x_k from `[x_k, x_{k−1}, x_{k−2}, x_{k−3}]`, not yet divided
/// by T_e^n (each caller scales them once, by 1/T_e^n or by 1/(limit·T_e^n)).
#[inline(always)]
pub fn backward(x: [f64; 4]) -> [f64; 3] {
    let [x0, x1, x2, x3] = x;
    [x0 - x1, x0 - 2.0 * x1 + x2, x0 - 3.0 * x1 + 3.0 * x2 - x3]
}

/// v, a, j of a whole sampled position by (2.30), with the axis at rest
/// before k = 0 (x_{−1} = x_{−2} = x_0), in axis units per s^n. Computed as
/// differences of differences (v from x, a from v, j from a), which rounds
/// differently from [`backward`] scaled by 1/T_e^n; the drive responses have
/// always been reported this way, so it is kept for bit-identical results.
pub fn finite_differences(x: &[f64], te: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = x.len();
    let mut v = vec![0.0; n];
    let mut a = vec![0.0; n];
    let mut j = vec![0.0; n];
    for k in 1..n {
        v[k] = (x[k] - x[k - 1]) / te;
        a[k] = (v[k] - v[k - 1]) / te;
        j[k] = (a[k] - a[k - 1]) / te;
    }
    (v, a, j)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backward_differences_of_a_cubic_eq_2_30() {
        // x = t³ sampled at T_e = 1: Δ³x = 3! exactly, Δ²x at t = 3 is 27 − 16 + 1 = 12, Δx = 19.
        let x = |t: f64| t * t * t;
        assert_eq!(backward([x(3.0), x(2.0), x(1.0), x(0.0)]), [19.0, 12.0, 6.0]);
    }

    #[test]
    fn finite_differences_start_at_rest() {
        // (2.30) with the axis at rest before the first sample: a step of 1 at k = 1.
        let (v, a, j) = finite_differences(&[0.0, 1.0, 1.0, 1.0], 0.5);
        assert_eq!(v, [0.0, 2.0, 0.0, 0.0]);
        assert_eq!(a, [0.0, 4.0, -4.0, 0.0]);
        assert_eq!(j, [0.0, 8.0, -16.0, 8.0]);
    }
}
