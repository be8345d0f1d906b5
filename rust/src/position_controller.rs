//! RST (GPC) position controller in the nonlinear axis drive (thesis Ch.4 §3,
//! Fig 4.14, Fig 4.15).
//!
//! ```text
//!  w ─► T(q) ─►(+)─► 1/S(q⁻¹) ─u─► ×K^global ─U─► fine interp. ─► velocity/current loops ─► x
//!                ▲−                                                                       │
//!                └──────────────── R(q⁻¹) ◄── y = x sampled at Te ◄──────────────────────┘
//! ```
//!
//! At instant k the controller reads y_k = x_k and computes
//! s₀·u_k = Σ_m t_m·w(k + p + m) − Σ_i r_i·y_{k−i} − Σ_{i≥1} s_i·u_{k−i}
//! (p = `t_first_power`; T may reach into future setpoints, which is fine
//! offline), then U_k = K^global_k·u_k drives the interval (k·Te, (k+1)·Te]
//! exactly as the P + FFW command does ([`AxisDrive::apply_command`]). The
//! past u in the recursion are the controller outputs before K^global
//! (Fig 4.15: the global gain sits after the controller).
//!
//! Positions enter relative to the first setpoint (the axis starts at rest
//! there): w and y are offset by x_ref,0, so the law does not depend on the
//! absolute position even when R(1) ≠ T(1) (printed (4.10) has no exact
//! integrator). Setpoints before k = 0 are w_0 (rest), after the end the last
//! one (held), as [`crate::gpc::simulate`] does.
//!
//! The P + FFW path of [`crate::drive`] is untouched. The RST state
//! ([`RstState`]: past u and y) is a small `Copy` value, and
//! [`RstDriveState`] (drive + controller) is the snapshot of a search.

use rayon::prelude::*;

use crate::drive::{finite_differences, AxisDrive, AxisResponse, CurrentStats, DriveOptions, DriveState, Schedule};
use crate::errors::{OgaError, Result};
use crate::linear::check_poly;
use crate::machine::{AxisId, Machine};

/// Largest degree of R and of S (the left-hand polynomial) the fixed-size
/// controller state holds. (4.11) has degree 3.
pub const RST_MAX_DEGREE: usize = 8;

/// A validated RST law S(q⁻¹)u(t) = T(q)w(t) − R(q⁻¹)y(t).
#[derive(Debug, Clone, PartialEq)]
pub struct RstLaw {
    r: Vec<f64>,
    s: Vec<f64>,
    t: Vec<f64>,
    t_first_power: i32,
}

/// `p` by [`check_poly`], and of degree at most `max_len` − 1.
fn check_poly_degree(name: &str, p: &[f64], max_len: usize) -> Result<()> {
    check_poly(name, p)?;
    if p.len() > max_len {
        return Err(OgaError::input(name, format!("degree {} exceeds the supported {}", p.len() - 1, max_len - 1)));
    }
    Ok(())
}

impl RstLaw {
    /// `r`, `s` in q⁻¹ (coefficient i multiplies q⁻ⁱ), `t[i]` multiplies
    /// q^(t_first_power + i). Errors on empty or non-finite polynomials,
    /// s[0] = 0 (improper) and degrees above [`RST_MAX_DEGREE`].
    pub fn new(r: Vec<f64>, s: Vec<f64>, t: Vec<f64>, t_first_power: i32) -> Result<RstLaw> {
        check_poly_degree("rst.r", &r, RST_MAX_DEGREE + 1)?;
        check_poly_degree("rst.s", &s, RST_MAX_DEGREE + 1)?;
        check_poly("rst.t", &t)?;
        if s[0] == 0.0 {
            return Err(OgaError::input("rst.s", "s[0] = 0: the controller is improper"));
        }
        if t.len() > 100_000 || t_first_power.unsigned_abs() > 100_000 {
            return Err(OgaError::input("rst.t", "T(q) is unreasonably long"));
        }
        Ok(RstLaw { r, s, t, t_first_power })
    }

    /// Σ_m t_m·(w(k + p + m) − w_0), with w held at both ends.
    #[inline]
    pub fn reference_term(&self, w: &[f64], k: usize) -> f64 {
        let n = w.len() as i64;
        let w0 = w[0];
        let base = k as i64 + self.t_first_power as i64;
        let mut acc = 0.0;
        for (m, &tm) in self.t.iter().enumerate() {
            let idx = (base + m as i64).clamp(0, n - 1) as usize;
            acc += tm * (w[idx] - w0);
        }
        acc
    }

    /// Controller output u_k (before K^global) from the reference term and
    /// the actual position y_k (both relative to the origin); updates the
    /// controller's past values.
    #[inline]
    pub fn control(&self, c: &mut RstState, tw: f64, y: f64) -> f64 {
        let mut v = tw - self.r[0] * y;
        for i in 1..self.r.len() {
            v -= self.r[i] * c.y[i - 1];
        }
        for i in 1..self.s.len() {
            v -= self.s[i] * c.u[i - 1];
        }
        let u = v / self.s[0];
        c.y.copy_within(0..RST_MAX_DEGREE - 1, 1);
        c.y[0] = y;
        c.u.copy_within(0..RST_MAX_DEGREE - 1, 1);
        c.u[0] = u;
        u
    }
}

/// Past values of the RST controller: `u[i]` = u_{k−1−i}, `y[i]` = y_{k−1−i}
/// (relative to `origin`). From rest: zeros.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RstState {
    pub u: [f64; RST_MAX_DEGREE],
    pub y: [f64; RST_MAX_DEGREE],
    /// The position the law is relative to (the first setpoint).
    pub origin: f64,
}

/// Snapshot of an axis under RST control: drive state plus controller state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RstDriveState {
    pub drive: DriveState,
    pub ctrl: RstState,
}

impl RstDriveState {
    /// At rest at the first setpoint `w0`.
    pub fn rest(drive: &AxisDrive, w0: f64) -> RstDriveState {
        RstDriveState {
            drive: drive.rest_state(w0),
            ctrl: RstState { u: [0.0; RST_MAX_DEGREE], y: [0.0; RST_MAX_DEGREE], origin: w0 },
        }
    }
}

/// Position-loop instant k under RST control with global gain `kg`: computes
/// U_k = kg·u_k and simulates the interval to instant k+1. Returns U_k.
#[inline]
pub fn step_rst(
    drive: &AxisDrive,
    st: &mut RstDriveState,
    law: &RstLaw,
    w: &[f64],
    k: usize,
    kg: f64,
    stats: &mut CurrentStats,
) -> f64 {
    let tw = law.reference_term(w, k);
    let y = st.drive.x - st.ctrl.origin;
    let u = law.control(&mut st.ctrl, tw, y);
    let cmd = kg * u;
    let v_ref = (w[k] - st.drive.ref_prev) / drive.te;
    drive.note_setpoint_velocity(&mut st.drive, v_ref);
    drive.apply_command(&mut st.drive, cmd, stats, &mut ());
    st.drive.ref_prev = w[k];
    cmd
}

/// Input of one axis under RST control.
#[derive(Debug, Clone, Copy)]
pub struct RstAxisInput<'a> {
    pub axis: AxisId,
    pub x_ref: &'a [f64],
    pub law: &'a RstLaw,
    pub kg: Schedule<'a>,
}

/// Simulates one axis with the RST position controller over the whole
/// setpoint sequence, from rest at the first setpoint. Same response layout
/// as [`crate::drive::simulate_axis`].
pub fn simulate_axis_rst(
    machine: &Machine,
    te: f64,
    inp: &RstAxisInput,
    options: DriveOptions,
) -> Result<AxisResponse> {
    let n = inp.x_ref.len();
    let col = inp.axis.name();
    if n < 2 {
        return Err(OgaError::input(col, format!("need at least 2 setpoints, got {n}")));
    }
    if let Some(k) = inp.x_ref.iter().position(|v| !v.is_finite()) {
        return Err(OgaError::input_at(col, k, format!("setpoint is not finite ({})", inp.x_ref[k])));
    }
    inp.kg.validate(&format!("kglobal_{col}"), n)?;
    let drive = AxisDrive::new(machine, inp.axis, te, options)?;
    let mut st = RstDriveState::rest(&drive, inp.x_ref[0]);
    let mut out = AxisResponse {
        x: Vec::with_capacity(n),
        command: Vec::with_capacity(n),
        i_abs_max: Vec::with_capacity(n),
        di_abs_max: Vec::with_capacity(n),
        i_util_max: Vec::with_capacity(n),
        ..Default::default()
    };
    out.x.push(st.drive.x);
    out.i_abs_max.push(st.drive.i.abs());
    out.di_abs_max.push(0.0);
    out.i_util_max.push(st.drive.i.abs() / drive.current_limit_at(0.0));
    for k in 0..n {
        let mut stats = CurrentStats::default();
        let u = step_rst(&drive, &mut st, inp.law, inp.x_ref, k, inp.kg.at(k), &mut stats);
        out.command.push(u);
        if k + 1 < n {
            out.x.push(st.drive.x);
            out.i_abs_max.push(stats.i_abs_max);
            out.di_abs_max.push(stats.di_abs_max);
            out.i_util_max.push(stats.i_util_max);
        }
        if !st.drive.x.is_finite() {
            return Err(OgaError::input(col, format!("the RST closed loop diverged at sample {k}")));
        }
    }
    let (v, a, j) = finite_differences(&out.x, te);
    out.vel = v;
    out.acc = a;
    out.jerk = j;
    Ok(out)
}

/// Several independent RST axes in parallel; order follows `inputs`.
pub fn simulate_axes_rst(
    machine: &Machine,
    te: f64,
    inputs: &[RstAxisInput],
    options: DriveOptions,
) -> Result<Vec<AxisResponse>> {
    let n0 = inputs.first().map(|i| i.x_ref.len()).unwrap_or(0);
    for inp in inputs {
        if inp.x_ref.len() != n0 {
            return Err(OgaError::input(
                inp.axis.name(),
                format!("has {} setpoints, the first axis has {}", inp.x_ref.len(), n0),
            ));
        }
    }
    inputs.par_iter().map(|inp| simulate_axis_rst(machine, te, inp, options)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::{simulate_axis, AxisInput, Gains};

    fn law_4_11() -> RstLaw {
        RstLaw::new(
            vec![90.8526, -160.3818, 67.1472, 4.2234],
            vec![1.0, -1.9246, 1.1778, -0.2262],
            vec![
                0.2534, 0.1279, 0.0346, -0.0475, -0.1162, -0.1712, -0.2124, -0.2404, -0.2558, -0.2596, -0.2531,
                -0.2373, -14.2170, 17.4360,
            ],
            -1,
        )
        .unwrap()
    }

    #[test]
    fn p_ffw_path_unchanged_by_apply_command_split() {
        // step() == P+FFW command + apply_command, bit for bit.
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let x_ref: Vec<f64> = (0..100).map(|k| 3.0 * (k as f64 * 0.05).sin()).collect();
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x_ref,
            kp: Schedule::Const(1.2),
            kf: Schedule::Const(0.9),
            kg: Schedule::Const(1.0),
        };
        let r = simulate_axis(&m, te, &inp, DriveOptions::default()).unwrap();
        let d = AxisDrive::new(&m, AxisId::Y, te, DriveOptions::default()).unwrap();
        let mut st = d.rest_state(x_ref[0]);
        let mut s = CurrentStats::default();
        for (k, &xk) in x_ref[..99].iter().enumerate() {
            let u = 1.0 * (1.2 * crate::machine::KP_TO_PER_SECOND * (xk - st.x) + 0.9 * ((xk - st.ref_prev) / te));
            d.apply_command(&mut st, u, &mut s, &mut ());
            st.ref_prev = xk;
            assert_eq!(st.x.to_bits(), r.x[k + 1].to_bits());
        }
        let _ = Gains { kp: 0.0, kf: 0.0, kg: 0.0 };
    }

    #[test]
    fn rst_snapshot_restore_is_bit_identical() {
        let m = Machine::mikron_ucp710();
        let te = 0.001;
        let x: Vec<f64> = (0..600).map(|k| 2.0 * (1.0 - (k as f64 * 0.01).cos())).collect();
        let law = law_4_11();
        let inp = RstAxisInput { axis: AxisId::Y, x_ref: &x, law: &law, kg: Schedule::Const(1.0) };
        let straight = simulate_axis_rst(&m, te, &inp, DriveOptions::default()).unwrap();
        let d = AxisDrive::new(&m, AxisId::Y, te, DriveOptions::default()).unwrap();
        let mut st = RstDriveState::rest(&d, x[0]);
        let mut s = CurrentStats::default();
        for k in 0..300 {
            step_rst(&d, &mut st, &law, &x, k, 1.0, &mut s);
        }
        let snap = st;
        let mut other = snap;
        for k in 300..350 {
            step_rst(&d, &mut other, &law, &x, k, 1.3, &mut s);
        }
        let mut st = snap;
        for k in 300..599 {
            step_rst(&d, &mut st, &law, &x, k, 1.0, &mut s);
            assert_eq!(st.drive.x.to_bits(), straight.x[k + 1].to_bits());
        }
    }

    #[test]
    fn bad_rst_is_rejected() {
        assert!(RstLaw::new(vec![], vec![1.0], vec![1.0], 0).is_err());
        assert!(RstLaw::new(vec![1.0], vec![0.0, 1.0], vec![1.0], 0).is_err());
        assert!(RstLaw::new(vec![f64::NAN], vec![1.0], vec![1.0], 0).is_err());
        assert!(RstLaw::new(vec![1.0; 10], vec![1.0], vec![1.0], 0).is_err());
    }
}
