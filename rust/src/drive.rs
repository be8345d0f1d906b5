//! Nonlinear multi-rate model of one CNC axis drive (thesis Ch.2 §1, Fig 2.1,
//! Fig 2.7, App. A).
//!
//! ```text
//!  x_ref ─►(P + velocity FFW)·K^global ─U─► fine interp. ─► PI velocity ─i_ref─► PI current ─u─► RL motor ─i─► J dΩ/dt = K_t(i − i_fr − i_g)
//!   at Te                                   (ramp over T_fi)   at T_v ▲          at T_c          back EMF K_eΩ        friction (A.9), stiction
//!                                                                      └── Ω delayed by the speed-feedback dead time ◄──┘
//! ```
//!
//! The velocity PI compares its setpoint with the speed of `feedback_delay`
//! ago (an integer number of T_v): a digital drive computes the speed actual
//! value from encoder position differences and smooths it, so it lags the
//! motor. This high-frequency phase lag is what brings the position-loop gain
//! limit of the identified Y model to the K^P,max = 3.4 of Table 3.1 while
//! the step still matches (3.1) and (4.10) (see
//! fixtures/calibration/velocity_loop_report.md).
//!
//! Sample semantics (ARCHITECTURE.md): at instant k the position loop reads the
//! actual position x_k (time k·Te), computes
//! U_k = K^global_k·(K^P_k·(1000/60)·(x_ref,k − x_k) + K^F_k·(x_ref,k − x_ref,k−1)/Te),
//! and the drive then runs the interval (k·Te, (k+1)·Te] with the velocity
//! command ramping from U_{k−1} to U_k over the fine-interpolation time. So the
//! gain value k shapes the response from sample k+1 on.
//!
//! Internal units: axis position in mm (linear) or degrees (rotary), axis
//! velocity in units/s, motor speed Ω in rad/s, currents in A, voltages in V.
//!
//! The state of one axis ([`DriveState`]) is a small `Copy` value: a search
//! snapshots it at instant k and simulates candidate horizons from the copy.

pub mod plain;

use rayon::prelude::*;

use crate::errors::{OgaError, Result};
use crate::friction::{compensation_scale, sliding_current, FrictionLaw};
use crate::machine::{AxisId, Machine, KP_TO_PER_SECOND, MAX_FEEDBACK_DELAY_STEPS};

/// Switches of the nonlinear model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveOptions {
    /// Friction law (A.9) of the machine file (stiction or regularised) and
    /// its friction compensation; off gives the linear drive.
    pub friction: bool,
    /// Clamp the current reference to f(V_m)/K_t of (2.36).
    pub saturate_current: bool,
    /// Include the constant gravity current of the machine file (Z).
    pub gravity: bool,
}

impl Default for DriveOptions {
    fn default() -> Self {
        DriveOptions { friction: true, saturate_current: true, gravity: true }
    }
}

/// Constants of one axis drive, precomputed from the machine file for a given
/// position-loop period.
#[derive(Debug, Clone)]
pub struct AxisDrive {
    pub axis: AxisId,
    pub te: f64,
    /// Velocity-loop steps per position-loop period.
    pub n_vel: usize,
    /// Current-loop steps per velocity-loop step.
    pub n_cur: usize,
    tc: f64,
    /// Velocity-loop steps over which the command ramps to its new value.
    ramp_steps: usize,
    /// Motor rad per axis unit (K^c of Fig 2.7).
    kc: f64,
    kpv: f64,
    kiv_tv: f64,
    /// Speed-feedback dead time, velocity-loop periods (0..=MAX_FEEDBACK_DELAY_STEPS).
    feedback_delay: usize,
    kpc: f64,
    kic_tc: f64,
    r: f64,
    ke: f64,
    /// exp(−R·T_c/L): exact decay of the RL circuit over one current step.
    elec_decay: f64,
    /// (1 − e^{−RT_c/L})/R: the RL step's gain from voltage to current.
    elec_gain: f64,
    /// K_p + K_p/T_i·T_c of the current PI.
    kpc_plus_kic_tc: f64,
    /// T_c/(2·K^c): axis travel per rad/s of summed speeds (trapezoid).
    half_tc_per_kc: f64,
    /// The limit table is flat up to this motor speed (rad/s)...
    flat_limit_speed: f64,
    /// ...at this current (A), and its inverse.
    flat_limit: f64,
    inv_flat_limit: f64,
    /// T_c·K_t/J: motor acceleration (rad/s^2) per ampere, times T_c.
    accel_per_amp_tc: f64,
    fr: [f64; 5],
    fr_vel: f64,
    /// Friction on with the regularised law (no stick state).
    regularised: bool,
    /// Half-width of the regularised band in motor speed, rad/s.
    band_omega: f64,
    /// 1/(1 + T_c·K_t/J·s_b), s_b the band's slope in A per rad/s: the
    /// implicit (stable) mechanics step inside the steep band.
    band_implicit: f64,
    /// Friction on and the compensation pulse enabled.
    fc_on: bool,
    /// Pulse amplitude a_fc, A.
    fc_amplitude: f64,
    /// Pulse decay over one velocity-loop period, exp(−T_v/t_fc).
    fc_decay: f64,
    /// Setpoint acceleration of full amplitude, axis units/s^2 (0: constant).
    fc_accel_ref: f64,
    gravity_current: f64,
    /// Torque-speed table converted to [rad/s of motor, A].
    current_limit: Vec<[f64; 2]>,
    pub options: DriveOptions,
}

/// Dynamic state of one axis between two position-loop instants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveState {
    /// Actual axis position, mm or deg.
    pub x: f64,
    /// Motor speed, rad/s.
    pub omega: f64,
    /// Armature current, A.
    pub i: f64,
    /// Velocity-PI integrator (its output share, A).
    pub vel_int: f64,
    /// Current-PI integrator (V).
    pub cur_int: f64,
    /// Velocity command of the previous position-loop instant, units/s.
    pub u_prev: f64,
    /// Previous position setpoint (for the feed-forward difference).
    pub ref_prev: f64,
    /// True while static friction holds the axis (|i| ≤ i0 at Ω = 0).
    pub stuck: bool,
    /// Motor speeds of the last `feedback_delay` velocity-loop steps (ring
    /// buffer, rad/s): the speed actual value the velocity PI sees.
    pub speed_history: [f64; MAX_FEEDBACK_DELAY_STEPS],
    /// Ring-buffer slot holding the speed of `feedback_delay` steps ago.
    pub speed_slot: usize,
    /// Friction-compensation current pulse added to the current reference, A.
    pub fc_current: f64,
    /// Sign (−1, 0, +1) of the last nonzero setpoint velocity.
    pub ref_dir: f64,
    /// Setpoint velocity of the previous instant, units/s.
    pub v_ref_prev: f64,
}

/// Gains in force at one instant: K^P (m/min/mm or rad/min/mrad), K^F, K^global.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    pub kp: f64,
    pub kf: f64,
    pub kg: f64,
}

/// A gain that is either one value or one value per position sample.
#[derive(Debug, Clone, Copy)]
pub enum Schedule<'a> {
    Const(f64),
    PerSample(&'a [f64]),
}

impl Schedule<'_> {
    #[inline]
    pub fn at(&self, k: usize) -> f64 {
        match self {
            Schedule::Const(v) => *v,
            Schedule::PerSample(s) => s[k],
        }
    }

    pub(crate) fn validate(&self, name: &str, n: usize) -> Result<()> {
        match self {
            Schedule::Const(v) => check_gain(name, None, *v),
            Schedule::PerSample(s) => {
                if s.len() != n {
                    return Err(OgaError::input(name, format!("schedule has {} values for {} setpoints", s.len(), n)));
                }
                s.iter().enumerate().try_for_each(|(k, v)| check_gain(name, Some(k), *v))
            }
        }
    }
}

fn check_gain(name: &str, k: Option<usize>, v: f64) -> Result<()> {
    let bad = if !v.is_finite() {
        Some(format!("gain must be finite, got {v}"))
    } else if v < 0.0 {
        Some(format!("gain must be >= 0, got {v}"))
    } else {
        None
    };
    match (bad, k) {
        (None, _) => Ok(()),
        (Some(m), Some(k)) => Err(OgaError::input_at(name, k, m)),
        (Some(m), None) => Err(OgaError::input(name, m)),
    }
}

/// Per-interval current statistics at the current-loop rate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CurrentStats {
    /// max |I| over the interval, A.
    pub i_abs_max: f64,
    /// max |ΔI| between consecutive current-loop samples (2.32), A.
    pub di_abs_max: f64,
    /// max |I| / I^max(V_m) of (2.36) over the interval (1.0 = at the limit).
    pub i_util_max: f64,
}

impl AxisDrive {
    /// Builds the drive of `axis` for a position-loop period `te` (s), which
    /// must be a multiple of the machine's velocity-loop period.
    pub fn new(machine: &Machine, axis: AxisId, te: f64, options: DriveOptions) -> Result<AxisDrive> {
        let h = &machine.machine;
        if !(te.is_finite() && te > 0.0) {
            return Err(OgaError::input("te", format!("position-loop period must be > 0 s, got {te}")));
        }
        let ratio = te / h.velocity_loop_period;
        if (ratio - ratio.round()).abs() > 1e-6 || ratio.round() < 1.0 {
            return Err(OgaError::input(
                "te",
                format!("{te} s is not a multiple of the velocity-loop period {} s", h.velocity_loop_period),
            ));
        }
        let n_vel = ratio.round() as usize;
        let n_cur = machine.current_steps_per_velocity_step();
        let tv = h.velocity_loop_period;
        let tc = h.current_loop_period;
        let t_fi = h.fine_interpolation_time.min(te);
        let ramp_steps = ((t_fi / tv).round() as usize).clamp(1, n_vel);
        let a = machine.axis(axis);
        let m = &a.motor;
        let kc = a.motor_rad_per_unit();
        let fr_vel = a.friction_velocity_factor() / kc;
        let fp = [a.friction.a, a.friction.b, a.friction.c, a.friction.d];
        let band_omega = a.friction.band / fr_vel;
        let band_slope = sliding_current(&fp, a.friction.band) / band_omega;
        let accel_per_amp_tc = tc * m.kt / a.mechanics.inertia;
        let fc = &a.friction_compensation;
        let elec_decay = (-m.r * tc / m.l).exp();
        let kic_tc = a.current_pi.kp / a.current_pi.ti * tc;
        // m/s^2 or rad/s^2 -> axis units/s^2.
        let to_internal_acc = if a.is_rotary() { 180.0 / std::f64::consts::PI } else { 1000.0 };
        // Motor speed in rad/s -> motor rpm for the torque-speed table.
        let current_limit = a
            .current_limit
            .torque_speed
            .iter()
            .map(|row| [row[0] * 2.0 * std::f64::consts::PI / 60.0, row[1] / m.kt])
            .collect::<Vec<[f64; 2]>>();
        // Interpolating in a flat first segment returns its value exactly, so
        // the fast path below it gives the table's bits.
        let (flat_limit_speed, flat_limit) = if current_limit[1][1] == current_limit[0][1] {
            (current_limit[1][0], current_limit[0][1])
        } else {
            (current_limit[0][0], current_limit[0][1])
        };
        Ok(AxisDrive {
            axis,
            te,
            n_vel,
            n_cur,
            tc,
            ramp_steps,
            kc,
            kpv: a.velocity_pi.kp,
            kiv_tv: a.velocity_pi.kp / a.velocity_pi.ti * tv,
            feedback_delay: machine.feedback_delay_steps(axis),
            kpc: a.current_pi.kp,
            kic_tc,
            r: m.r,
            ke: m.ke,
            elec_decay,
            elec_gain: (1.0 - elec_decay) / m.r,
            kpc_plus_kic_tc: a.current_pi.kp + kic_tc,
            half_tc_per_kc: 0.5 * tc / kc,
            flat_limit_speed,
            flat_limit,
            inv_flat_limit: 1.0 / flat_limit,
            accel_per_amp_tc,
            fr: [a.friction.a, a.friction.b, a.friction.c, a.friction.d, a.friction.i0],
            fr_vel,
            regularised: options.friction && a.friction.law == FrictionLaw::Regularised,
            band_omega,
            band_implicit: 1.0 / (1.0 + accel_per_amp_tc * band_slope),
            fc_on: options.friction && fc.enabled && fc.amplitude > 0.0,
            fc_amplitude: fc.amplitude,
            fc_decay: (-tv / fc.decay).exp(),
            fc_accel_ref: fc.accel_ref * to_internal_acc,
            gravity_current: if options.gravity { a.mechanics.gravity_current } else { 0.0 },
            current_limit,
            options,
        })
    }

    /// The state of an axis at rest at position `x0`, integrators preloaded so
    /// that the current holds the gravity load.
    pub fn rest_state(&self, x0: f64) -> DriveState {
        DriveState {
            x: x0,
            omega: 0.0,
            i: self.gravity_current,
            vel_int: self.gravity_current,
            cur_int: self.r * self.gravity_current,
            u_prev: 0.0,
            ref_prev: x0,
            stuck: self.options.friction && !self.regularised,
            speed_history: [0.0; MAX_FEEDBACK_DELAY_STEPS],
            speed_slot: 0,
            fc_current: 0.0,
            ref_dir: 0.0,
            v_ref_prev: 0.0,
        }
    }

    /// The speed actual value of this velocity step, the motor speed
    /// `feedback_delay` steps ago; records the current speed for later steps.
    #[inline]
    fn speed_feedback(&self, st: &mut DriveState) -> f64 {
        let d = self.feedback_delay;
        if d == 0 {
            return st.omega;
        }
        let old = st.speed_history[st.speed_slot];
        st.speed_history[st.speed_slot] = st.omega;
        st.speed_slot = if st.speed_slot + 1 == d { 0 } else { st.speed_slot + 1 };
        old
    }

    /// Friction current (A.9) at motor speed `omega` (rad/s), for a moving axis:
    /// a·e^{bV} + c·e^{dV} for V ≥ 0 and its odd continuation
    /// −a·e^{−bV} − c·e^{−dV} for V < 0 (Fig A.3 shows a symmetric law; the
    /// printed V ≤ 0 line does not meet −i_0 at V = 0⁻).
    #[inline]
    fn friction_current(&self, omega: f64) -> f64 {
        let [a, b, c, d, _] = self.fr;
        sliding_current(&[a, b, c, d], omega * self.fr_vel)
    }

    /// Records the setpoint velocity `v` (units/s) of this instant; at a sign
    /// change against the last nonzero one it starts the friction
    /// compensation pulse in the new direction. No-op when compensation is off.
    #[inline]
    pub fn note_setpoint_velocity(&self, st: &mut DriveState, v: f64) {
        if !self.fc_on {
            return;
        }
        if v != 0.0 {
            let dir = v.signum();
            if st.ref_dir != 0.0 && dir != st.ref_dir {
                let acc = (v - st.v_ref_prev) / self.te;
                st.fc_current = dir * self.fc_amplitude * compensation_scale(acc, self.fc_accel_ref);
            }
            st.ref_dir = dir;
        }
        st.v_ref_prev = v;
    }

    /// Mechanics step of the regularised law: motor speed after one current
    /// step from `omega_old` with drive current `drive` (A, gravity removed);
    /// `fr_sliding` is (A.9) at the speed of the velocity step's start.
    #[inline]
    fn regularised_speed(&self, omega_old: f64, drive: f64, fr_sliding: f64) -> f64 {
        if omega_old.abs() < self.band_omega {
            // Friction s_b·Ω inside the band, taken at the new speed: stable
            // however steep the band is.
            (omega_old + self.accel_per_amp_tc * drive) * self.band_implicit
        } else {
            let fr = if (omega_old > 0.0) == (fr_sliding > 0.0) && fr_sliding != 0.0 {
                fr_sliding
            } else {
                self.friction_current(omega_old)
            };
            omega_old + self.accel_per_amp_tc * (drive - fr)
        }
    }

    /// Current limit f(V_m)/K_t (2.36) at motor speed `omega` (rad/s).
    #[inline]
    pub fn current_limit_at(&self, omega: f64) -> f64 {
        let w = omega.abs();
        let t = &self.current_limit;
        if w <= t[0][0] {
            return t[0][1];
        }
        for p in t.windows(2) {
            if w <= p[1][0] {
                let s = (w - p[0][0]) / (p[1][0] - p[0][0]);
                return p[0][1] + s * (p[1][1] - p[0][1]);
            }
        }
        t[t.len() - 1][1]
    }

    /// One velocity-loop period with command `u` (axis units/s): PI velocity,
    /// then `n_cur` current-loop periods of PI current control, RL motor and
    /// mechanics. Updates `stats`; `sink` receives every current sample.
    #[inline]
    fn velocity_step<S: CurrentSink>(&self, st: &mut DriveState, u: f64, stats: &mut CurrentStats, sink: &mut S) {
        let omega_ref = u * self.kc;
        let ev = omega_ref - self.speed_feedback(st);
        let unclamped = self.kpv * ev + st.vel_int + self.kiv_tv * ev;
        // The limit f(V_m)/K_t is taken once per velocity step: V_m barely
        // changes within 125 µs, and the table lookup is the costliest part.
        let (lim, inv_lim) = if st.omega.abs() <= self.flat_limit_speed {
            (self.flat_limit, self.inv_flat_limit)
        } else {
            let lim = self.current_limit_at(st.omega);
            (lim, 1.0 / lim)
        };
        let mut i_ref = unclamped;
        if self.fc_on {
            // The compensation pulse is a feed-forward current: added after
            // the PI and limited with its output by the clamp.
            i_ref += st.fc_current;
            st.fc_current *= self.fc_decay;
            if st.fc_current.abs() < 1e-9 {
                st.fc_current = 0.0;
            }
        }
        let requested = i_ref;
        if self.options.saturate_current {
            i_ref = i_ref.clamp(-lim, lim);
        }
        // Conditional integration (anti-windup): freeze the integrator while
        // the current reference is clamped and the error pushes further out.
        if i_ref == requested || (requested > i_ref) != (ev > 0.0) {
            st.vel_int += self.kiv_tv * ev;
        }
        let fr_on = self.options.friction;
        let i0 = self.fr[4];
        // The sliding-friction current (A.9) is evaluated once per velocity
        // step (8 kHz): it varies slowly with speed, and its two exponentials
        // dominate the cost of a horizon. Stiction and zero crossings are still
        // resolved at every current step.
        let fr_sliding = if fr_on && !st.stuck && !(self.regularised && st.omega.abs() < self.band_omega) {
            self.friction_current(st.omega)
        } else {
            0.0
        };
        for _ in 0..self.n_cur {
            let ei = i_ref - st.i;
            // voltage = K_p·e + (integrator after this step's increment),
            // grouped so that it does not wait for the integrator update.
            let voltage = self.kpc_plus_kic_tc * ei + st.cur_int;
            st.cur_int += self.kic_tc * ei;
            // Exact RL response to a constant voltage and back EMF over T_c,
            // i_inf + (i − i_inf)·e^{−RT_c/L} with i_inf = (voltage − K_e·Ω)/R,
            // regrouped without the division on the loop's critical path.
            let i_new = self.elec_gain * (voltage - self.ke * st.omega) + self.elec_decay * st.i;
            let di = (i_new - st.i).abs();
            st.i = i_new;
            sink.push(i_new);
            // Mechanics J dΩ/dt = K_t (i − i_fr − i_g), stiction at Ω = 0.
            let drive = st.i - self.gravity_current;
            let omega_old = st.omega;
            if self.regularised {
                st.omega = self.regularised_speed(omega_old, drive, fr_sliding);
            } else if fr_on && st.stuck {
                if drive.abs() > i0 {
                    st.stuck = false;
                    st.omega = self.accel_per_amp_tc * (drive - i0.copysign(drive));
                }
            } else {
                let fr = if !fr_on {
                    0.0
                } else if omega_old == 0.0 || (omega_old > 0.0) != (fr_sliding > 0.0) {
                    // Just broke away (or sign mismatch): friction at V = 0±.
                    self.friction_current(omega_old)
                } else {
                    fr_sliding
                };
                let new = st.omega + self.accel_per_amp_tc * (drive - fr);
                if fr_on && new != 0.0 && (new > 0.0) != (omega_old > 0.0) && omega_old != 0.0 {
                    // The speed crossed zero within the step: friction stops it.
                    st.omega = 0.0;
                    st.stuck = drive.abs() <= i0;
                } else {
                    st.omega = new;
                }
            }
            st.x += (omega_old + st.omega) * self.half_tc_per_kc;
            let ia = st.i.abs();
            if ia > stats.i_abs_max {
                stats.i_abs_max = ia;
            }
            if di > stats.di_abs_max {
                stats.di_abs_max = di;
            }
            let util = ia * inv_lim;
            if util > stats.i_util_max {
                stats.i_util_max = util;
            }
        }
    }

    /// Position-loop instant k: computes U_k from the actual position and the
    /// setpoint, then simulates the interval to instant k+1.
    /// Returns the velocity command U_k (units/s).
    #[inline]
    pub fn step(&self, st: &mut DriveState, x_ref: f64, g: Gains, stats: &mut CurrentStats) -> f64 {
        self.step_traced(st, x_ref, g, stats, &mut ())
    }

    /// [`AxisDrive::step`] that also hands every current-loop sample to `sink`.
    #[inline]
    pub fn step_traced<S: CurrentSink>(
        &self,
        st: &mut DriveState,
        x_ref: f64,
        g: Gains,
        stats: &mut CurrentStats,
        sink: &mut S,
    ) -> f64 {
        let vff = (x_ref - st.ref_prev) / self.te;
        self.note_setpoint_velocity(st, vff);
        let u = g.kg * (g.kp * KP_TO_PER_SECOND * (x_ref - st.x) + g.kf * vff);
        self.apply_command(st, u, stats, sink);
        st.ref_prev = x_ref;
        u
    }

    /// Runs the interval (k·Te, (k+1)·Te] with the velocity command `u`
    /// (units/s) computed by any position controller at instant k: the
    /// command ramps from the previous one over the fine-interpolation time.
    /// Sets `st.u_prev = u`; `st.ref_prev` is left to the caller.
    #[inline]
    pub fn apply_command<S: CurrentSink>(&self, st: &mut DriveState, u: f64, stats: &mut CurrentStats, sink: &mut S) {
        let u0 = st.u_prev;
        let inv = 1.0 / self.ramp_steps as f64;
        for m in 1..=self.n_vel {
            let frac = if m >= self.ramp_steps { 1.0 } else { m as f64 * inv };
            self.velocity_step(st, u0 + (u - u0) * frac, stats, sink);
        }
        st.u_prev = u;
    }

    /// Simulates samples `k0..k0+positions.len()` from `st`, writing actual
    /// positions x_{k+1}. For the searches: no allocation, no validation.
    pub fn run_horizon(
        &self,
        st: &mut DriveState,
        x_ref: &[f64],
        gains: &[Gains],
        positions: &mut [f64],
        stats: &mut [CurrentStats],
    ) {
        for k in 0..x_ref.len() {
            let mut s = CurrentStats::default();
            self.step(st, x_ref[k], gains[k], &mut s);
            positions[k] = st.x;
            stats[k] = s;
        }
    }
}

/// Receiver of the current samples at the current-loop rate.
pub trait CurrentSink {
    fn push(&mut self, i: f64);
}

/// No recording (compiles away).
impl CurrentSink for () {
    #[inline(always)]
    fn push(&mut self, _i: f64) {}
}

impl CurrentSink for Vec<f64> {
    #[inline(always)]
    fn push(&mut self, i: f64) {
        Vec::push(self, i)
    }
}

/// Input of one axis simulation.
#[derive(Debug, Clone, Copy)]
pub struct AxisInput<'a> {
    pub axis: AxisId,
    /// Position setpoints x_ref,k (mm or deg), k = 0..N−1, at Te.
    pub x_ref: &'a [f64],
    pub kp: Schedule<'a>,
    pub kf: Schedule<'a>,
    pub kg: Schedule<'a>,
}

/// Response of one axis, one value per position sample k = 0..N−1.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AxisResponse {
    /// Actual position x_k, mm or deg.
    pub x: Vec<f64>,
    /// Velocity, acceleration, jerk by the backward differences of (2.30), per second powers.
    pub vel: Vec<f64>,
    pub acc: Vec<f64>,
    pub jerk: Vec<f64>,
    /// Velocity command U_k of the position controller, units/s.
    pub command: Vec<f64>,
    /// Current statistics over the interval ((k−1)Te, kTe] (zero at k = 0).
    pub i_abs_max: Vec<f64>,
    pub di_abs_max: Vec<f64>,
    pub i_util_max: Vec<f64>,
    /// Motor current at every current-loop sample, from t = 0 (the rest
    /// value) to (N−1)·Te, when requested.
    pub current_trace: Option<Vec<f64>>,
}

pub use crate::differences::finite_differences;

fn validate_input(inp: &AxisInput) -> Result<()> {
    let n = inp.x_ref.len();
    let col = inp.axis.name();
    if n < 2 {
        return Err(OgaError::input(col, format!("need at least 2 setpoints, got {n}")));
    }
    if let Some(k) = inp.x_ref.iter().position(|v| !v.is_finite()) {
        return Err(OgaError::input_at(col, k, format!("setpoint is not finite ({})", inp.x_ref[k])));
    }
    inp.kp.validate(&format!("kp_{col}"), n)?;
    inp.kf.validate(&format!("kf_{col}"), n)?;
    inp.kg.validate(&format!("kglobal_{col}"), n)?;
    Ok(())
}

/// Simulates one axis over the whole setpoint sequence, starting at rest at
/// the first setpoint.
pub fn simulate_axis(machine: &Machine, te: f64, inp: &AxisInput, options: DriveOptions) -> Result<AxisResponse> {
    simulate_axis_traced(machine, te, inp, options, false)
}

/// [`simulate_axis`], optionally recording the current at the current-loop rate.
pub fn simulate_axis_traced(
    machine: &Machine,
    te: f64,
    inp: &AxisInput,
    options: DriveOptions,
    record_currents: bool,
) -> Result<AxisResponse> {
    validate_input(inp)?;
    let drive = AxisDrive::new(machine, inp.axis, te, options)?;
    let n = inp.x_ref.len();
    let mut st = drive.rest_state(inp.x_ref[0]);
    let mut out = AxisResponse {
        x: Vec::with_capacity(n),
        command: Vec::with_capacity(n),
        i_abs_max: Vec::with_capacity(n),
        di_abs_max: Vec::with_capacity(n),
        i_util_max: Vec::with_capacity(n),
        ..Default::default()
    };
    out.x.push(st.x);
    out.i_abs_max.push(st.i.abs());
    out.di_abs_max.push(0.0);
    out.i_util_max.push(st.i.abs() / drive.current_limit_at(0.0));
    let mut trace: Vec<f64> = Vec::new();
    if record_currents {
        trace.reserve((n - 1) * drive.n_vel * drive.n_cur + 1);
        trace.push(st.i);
    }
    for k in 0..n {
        let mut stats = CurrentStats::default();
        let g = Gains { kp: inp.kp.at(k), kf: inp.kf.at(k), kg: inp.kg.at(k) };
        let u = if record_currents && k + 1 < n {
            drive.step_traced(&mut st, inp.x_ref[k], g, &mut stats, &mut trace)
        } else {
            drive.step(&mut st, inp.x_ref[k], g, &mut stats)
        };
        out.command.push(u);
        if k + 1 < n {
            out.x.push(st.x);
            out.i_abs_max.push(stats.i_abs_max);
            out.di_abs_max.push(stats.di_abs_max);
            out.i_util_max.push(stats.i_util_max);
        }
    }
    let (v, a, j) = finite_differences(&out.x, te);
    out.vel = v;
    out.acc = a;
    out.jerk = j;
    out.current_trace = record_currents.then_some(trace);
    Ok(out)
}

/// Simulates several independent axes in parallel (rayon); the result order
/// follows `inputs` and does not depend on the thread count.
pub fn simulate_axes(
    machine: &Machine,
    te: f64,
    inputs: &[AxisInput],
    options: DriveOptions,
) -> Result<Vec<AxisResponse>> {
    simulate_axes_traced(machine, te, inputs, options, false)
}

/// [`simulate_axes`], optionally recording currents at the current-loop rate.
pub fn simulate_axes_traced(
    machine: &Machine,
    te: f64,
    inputs: &[AxisInput],
    options: DriveOptions,
    record_currents: bool,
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
    inputs.par_iter().map(|inp| simulate_axis_traced(machine, te, inp, options, record_currents)).collect()
}

/// Velocity-loop step response (the identification experiment of Ch.3 §1.2):
/// the axis at rest receives a velocity command step of `amplitude` (m/min for
/// linear axes, rpm for rotary) at t = 0, applied directly to the velocity loop
/// (zero-order hold, no fine interpolation, position loop open). Returns the
/// actual axis velocity, in the unit of `amplitude`, sampled every `te_sample`
/// seconds from t = 0 to `duration` inclusive.
pub fn velocity_step_response(
    machine: &Machine,
    axis: AxisId,
    amplitude: f64,
    te_sample: f64,
    duration: f64,
    options: DriveOptions,
) -> Result<Vec<f64>> {
    if !amplitude.is_finite() {
        return Err(OgaError::input("amplitude", format!("must be finite, got {amplitude}")));
    }
    if !(duration.is_finite() && duration > 0.0) {
        return Err(OgaError::input("duration", format!("must be > 0 s, got {duration}")));
    }
    let drive = AxisDrive::new(machine, axis, te_sample, options)?;
    let a = machine.axis(axis);
    // API unit -> axis units/s.
    let to_internal = if a.is_rotary() { 360.0 / 60.0 } else { 1000.0 / 60.0 };
    let u = amplitude * to_internal;
    let n = (duration / te_sample).round() as usize;
    let mut st = drive.rest_state(0.0);
    let mut out = Vec::with_capacity(n + 1);
    out.push(0.0);
    let mut stats = CurrentStats::default();
    for _ in 0..n {
        for _ in 0..drive.n_vel {
            drive.velocity_step(&mut st, u, &mut stats, &mut ());
        }
        out.push(st.omega / drive.kc / to_internal);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::machine::MIKRON_UCP710_TOML as MIKRON_UCP710_TOML_FOR_TESTS;

    fn ramp(n: usize, te: f64, v: f64, hold: usize) -> Vec<f64> {
        // At rest for `hold` samples, then constant velocity v (units/s).
        (0..n).map(|k| if k < hold { 0.0 } else { (k - hold) as f64 * te * v }).collect()
    }

    fn no_friction() -> DriveOptions {
        DriveOptions { friction: false, ..Default::default() }
    }

    #[test]
    fn steady_state_ramp_error_matches_p_ffw_formula() {
        // Best fixed gains of Table 3.2 (Y: K^P = 1.2, K^F = 0.9), friction off:
        // the steady tracking error of a ramp is (1 − K^F)·v / (K^P·1000/60).
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let v = 50.0; // mm/s = 3 m/min
        let x_ref = ramp(600, te, v, 5);
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x_ref,
            kp: Schedule::Const(1.2),
            kf: Schedule::Const(0.9),
            kg: Schedule::Const(1.0),
        };
        let r = simulate_axis(&m, te, &inp, no_friction()).unwrap();
        let expected = (1.0 - 0.9) * v / (1.2 * KP_TO_PER_SECOND);
        let e = x_ref[599] - r.x[599];
        assert!(((e - expected) / expected).abs() < 0.01, "e = {e}, expected {expected}");
    }

    #[test]
    fn snapshot_and_continue_is_bit_identical() {
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let x_ref: Vec<f64> = (0..200).map(|k| 10.0 * (k as f64 * 0.03).sin()).collect();
        let kp: Vec<f64> = (0..200).map(|k| 1.0 + 0.01 * (k % 7) as f64).collect();
        let inp = AxisInput {
            axis: AxisId::Z,
            x_ref: &x_ref,
            kp: Schedule::PerSample(&kp),
            kf: Schedule::Const(0.8),
            kg: Schedule::Const(1.0),
        };
        let straight = simulate_axis(&m, te, &inp, DriveOptions::default()).unwrap();

        let drive = AxisDrive::new(&m, AxisId::Z, te, DriveOptions::default()).unwrap();
        let mut st = drive.rest_state(x_ref[0]);
        let mut xs = vec![st.x];
        let gains = |k: usize| Gains { kp: kp[k], kf: 0.8, kg: 1.0 };
        let mut stats = CurrentStats::default();
        for (k, &xr) in x_ref.iter().enumerate().take(120) {
            drive.step(&mut st, xr, gains(k), &mut stats);
            xs.push(st.x);
        }
        let snap = st; // snapshot (Copy)
                       // Branch: simulate something else, then restore and continue.
        let mut other = snap;
        for &xr in &x_ref[120..150] {
            drive.step(&mut other, xr + 1.0, Gains { kp: 2.0, kf: 0.0, kg: 1.0 }, &mut stats);
        }
        let mut st = snap;
        for (k, &xr) in x_ref.iter().enumerate().take(199).skip(120) {
            drive.step(&mut st, xr, gains(k), &mut stats);
            xs.push(st.x);
        }
        assert_eq!(xs.len(), straight.x.len());
        for (a, b) in xs.iter().zip(&straight.x) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn stiction_holds_axis_below_i0() {
        // (A.9): |i| <= i0 at V = 0 keeps the axis still. A tiny setpoint step
        // whose proportional current stays below i0 must not move the axis.
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let x_ref = vec![0.0, 1e-7, 1e-7, 1e-7];
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x_ref,
            kp: Schedule::Const(1.0),
            kf: Schedule::Const(0.0),
            kg: Schedule::Const(1.0),
        };
        let r = simulate_axis(&m, te, &inp, DriveOptions::default()).unwrap();
        assert!(r.x.iter().all(|&x| x == 0.0), "{:?}", r.x);
    }

    #[test]
    fn parallel_axes_equal_sequential() {
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let a: Vec<f64> = (0..300).map(|k| 5.0 * (k as f64 * 0.02).sin()).collect();
        let b: Vec<f64> = (0..300).map(|k| 3.0 * (k as f64 * 0.015).cos()).collect();
        let c: Vec<f64> = (0..300).map(|k| 2.0 * (k as f64 * 0.01).sin()).collect();
        let mk = |axis, x: &'static [f64]| AxisInput {
            axis,
            x_ref: x,
            kp: Schedule::Const(1.2),
            kf: Schedule::Const(0.9),
            kg: Schedule::Const(1.0),
        };
        let (a, b, c): (&'static [f64], &'static [f64], &'static [f64]) = (a.leak(), b.leak(), c.leak());
        let inputs = [mk(AxisId::Y, a), mk(AxisId::Z, b), mk(AxisId::A, c)];
        let par = simulate_axes(&m, te, &inputs, DriveOptions::default()).unwrap();
        for (inp, p) in inputs.iter().zip(&par) {
            let s = simulate_axis(&m, te, inp, DriveOptions::default()).unwrap();
            assert_eq!(&s, p);
        }
    }

    #[test]
    fn bad_schedules_are_rejected_with_sample() {
        let m = Machine::mikron_ucp710();
        let x = vec![0.0; 10];
        let kp = vec![1.0; 9];
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x,
            kp: Schedule::PerSample(&kp),
            kf: Schedule::Const(1.0),
            kg: Schedule::Const(1.0),
        };
        assert!(simulate_axis(&m, 0.006, &inp, DriveOptions::default()).unwrap_err().to_string().contains("kp_Y"));
        let mut kf = vec![1.0; 10];
        kf[4] = -0.1;
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x,
            kp: Schedule::Const(1.0),
            kf: Schedule::PerSample(&kf),
            kg: Schedule::Const(1.0),
        };
        let e = simulate_axis(&m, 0.006, &inp, DriveOptions::default()).unwrap_err().to_string();
        assert!(e.contains("kf_Y") && e.contains("sample 4"), "{e}");
        let mut xr = vec![0.0; 10];
        xr[3] = f64::NAN;
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &xr,
            kp: Schedule::Const(1.0),
            kf: Schedule::Const(1.0),
            kg: Schedule::Const(1.0),
        };
        assert!(simulate_axis(&m, 0.006, &inp, DriveOptions::default()).unwrap_err().to_string().contains("sample 3"));
    }

    #[test]
    fn current_trace_is_consistent_with_per_sample_stats() {
        // (2.31)-(2.32): the trace at T'_e has (N−1)·Te/T'_e + 1 samples, and its
        // per-interval max |I| and max |ΔI| are the per-sample statistics.
        let m = Machine::mikron_ucp710();
        let te = m.machine.te;
        let x_ref: Vec<f64> = (0..50).map(|k| 0.02 * (k * k) as f64).collect();
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x_ref,
            kp: Schedule::Const(1.2),
            kf: Schedule::Const(0.9),
            kg: Schedule::Const(1.0),
        };
        let plain = simulate_axis(&m, te, &inp, DriveOptions::default()).unwrap();
        let r = simulate_axis_traced(&m, te, &inp, DriveOptions::default(), true).unwrap();
        let tr = r.current_trace.clone().unwrap();
        let per = m.velocity_steps_per_te() * m.current_steps_per_velocity_step();
        assert_eq!(tr.len(), 49 * per + 1);
        for k in 1..50 {
            let seg = &tr[(k - 1) * per..=k * per];
            let imax = seg[1..].iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let dimax = seg.windows(2).fold(0.0f64, |a, w| a.max((w[1] - w[0]).abs()));
            assert_eq!(imax, r.i_abs_max[k]);
            assert_eq!(dimax, r.di_abs_max[k]);
        }
        assert_eq!(plain.x, r.x);
    }

    #[test]
    fn speed_feedback_dead_time_delays_the_controller_by_whole_velocity_periods() {
        // With a dead time of d·T_v the velocity PI sees Ω = 0 during the first
        // d steps after the step command: the responses for d = 4 and d = 8
        // (sampled at T_v) coincide while both still see rest, i.e. up to the
        // sample after step 4, and split at the next one; d = 0 differs from
        // d = 4 right after the first step whose feedback sees motion. Linear
        // drive (no friction, no clamp), so that every difference shows.
        let tv = 0.000125;
        let linear = DriveOptions { friction: false, saturate_current: false, gravity: false };
        let step = |d: usize| {
            let mut m = Machine::mikron_ucp710();
            m.axes.y.velocity_pi.feedback_delay = d as f64 * tv;
            velocity_step_response(&m, AxisId::Y, 15.0, tv, 40.0 * tv, linear).unwrap()
        };
        let (r0, r4, r8) = (step(0), step(4), step(8));
        for k in 0..=5 {
            assert_eq!(r4[k].to_bits(), r8[k].to_bits(), "sample {k}");
        }
        assert!((r4[6] - r8[6]).abs() > 1e-9 * r8[6].abs());
        assert_eq!(r0[1].to_bits(), r4[1].to_bits());
        assert!((r0[2] - r4[2]).abs() > 1e-9 * r4[2].abs());
        // Feedback still closes the loop: all three settle at the command.
        let long = |d: usize| {
            let mut m = Machine::mikron_ucp710();
            m.axes.y.velocity_pi.feedback_delay = d as f64 * tv;
            *velocity_step_response(&m, AxisId::Y, 15.0, 0.006, 0.3, linear).unwrap().last().unwrap()
        };
        for d in [0, 4, 8] {
            assert!((long(d) - 15.0).abs() < 1e-3 * 15.0, "d = {d}: {}", long(d));
        }
    }

    fn reversing_input(axis: AxisId, x: &[f64]) -> AxisInput<'_> {
        AxisInput { axis, x_ref: x, kp: Schedule::Const(1.2), kf: Schedule::Const(0.9), kg: Schedule::Const(1.0) }
    }

    /// Two sine periods with four reversals, and a dwell in between.
    fn reversing_setpoints(n: usize, amplitude: f64) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.006;
                if (1.6..1.9).contains(&t) {
                    amplitude * (1.6f64 * 4.0).sin()
                } else {
                    amplitude * (t * 4.0).sin()
                }
            })
            .collect()
    }

    #[test]
    fn fast_loop_stays_within_1e_12_mm_of_the_plain_order() {
        // The regrouped current step (no division on the critical path, flat
        // current-limit segment read directly) against the equations in their
        // plain order, on every axis, both laws and with compensation.
        let base = Machine::mikron_ucp710();
        let mut comp = base.with_friction_variant(crate::friction::FrictionVariant::Compensated);
        for id in AxisId::ALL {
            comp.axis_mut(id).friction_compensation.amplitude = 1.0;
            comp.axis_mut(id).friction_compensation.decay = 0.01;
        }
        let machines = [base.clone(), comp, base.with_friction_variant(crate::friction::FrictionVariant::Regularised)];
        let te = base.machine.te;
        let x = reversing_setpoints(700, 8.0);
        for m in &machines {
            for id in AxisId::ALL {
                for options in [DriveOptions::default(), no_friction()] {
                    let inp = reversing_input(id, &x);
                    let fast = simulate_axis(m, te, &inp, options).unwrap().x;
                    let plain = plain::simulate_positions_plain(m, te, &inp, options).unwrap();
                    let worst = fast.iter().zip(&plain).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    assert!(worst <= 1e-12, "{id:?} {options:?}: {worst:e}");
                }
            }
        }
    }

    #[test]
    fn compensation_off_reproduces_the_uncompensated_drive_bit_for_bit() {
        // No [friction_compensation] section, the bundled one (enabled = false),
        // and enabled with a zero amplitude: the same bits on every axis.
        let text: String = MIKRON_UCP710_TOML_FOR_TESTS
            .split("\n[")
            .filter(|sec| !sec.contains("friction_compensation]"))
            .collect::<Vec<_>>()
            .join("\n[");
        let without = Machine::from_toml_str(&text).unwrap();
        assert!(AxisId::ALL.iter().all(|&a| without.axis(a).friction_compensation == Default::default()));
        let bundled = Machine::mikron_ucp710();
        let mut zero = bundled.with_friction_variant(crate::friction::FrictionVariant::Compensated);
        for id in AxisId::ALL {
            zero.axis_mut(id).friction_compensation.amplitude = 0.0;
        }
        let te = bundled.machine.te;
        let x = reversing_setpoints(500, 6.0);
        for id in AxisId::ALL {
            let inp = reversing_input(id, &x);
            let r = simulate_axis(&without, te, &inp, DriveOptions::default()).unwrap();
            for m in [&bundled, &zero] {
                let o = simulate_axis(m, te, &inp, DriveOptions::default()).unwrap();
                assert!(r.x.iter().zip(&o.x).all(|(a, b)| a.to_bits() == b.to_bits()), "{id:?}");
                assert_eq!(r.i_abs_max, o.i_abs_max);
            }
        }
    }

    #[test]
    fn compensation_pulse_starts_at_setpoint_reversals_only() {
        // A pulse a_fc·e^{−t/t_fc} in the new direction at each sign change
        // of the setpoint velocity; none at the start from rest or after a
        // dwell that continues in the same direction.
        let mut m = Machine::mikron_ucp710().with_friction_variant(crate::friction::FrictionVariant::Compensated);
        m.axes.y.friction_compensation.amplitude = 2.0;
        m.axes.y.friction_compensation.decay = 0.004;
        let te = m.machine.te;
        let d = AxisDrive::new(&m, AxisId::Y, te, DriveOptions::default()).unwrap();
        let mut st = d.rest_state(0.0);
        // Setpoint velocity: 0, +, +, 0 (dwell), + (same direction), − (reversal), −.
        let x = [0.0, 0.1, 0.2, 0.2, 0.3, 0.25, 0.2];
        let g = Gains { kp: 1.2, kf: 0.9, kg: 1.0 };
        let mut pulse = vec![];
        for &xr in &x {
            d.step(&mut st, xr, g, &mut CurrentStats::default());
            pulse.push(st.fc_current);
        }
        assert!(pulse[..5].iter().all(|&p| p == 0.0), "{pulse:?}");
        // Full amplitude in the first velocity step, e^{−T_v/t_fc} less per step after.
        let e = |t: f64| -2.0 * (-t / 0.004f64).exp();
        assert!((pulse[5] - e(te)).abs() < 1e-9, "{pulse:?}");
        assert!((pulse[6] - e(2.0 * te)).abs() < 1e-9, "{pulse:?}");
    }

    #[test]
    fn regularised_law_has_no_stick_state() {
        // The step that stiction holds (|i| <= i0, see stiction_holds_axis_below_i0)
        // moves the regularised axis: the line through the band has no
        // breakaway level; it creeps towards the setpoint.
        let m = Machine::mikron_ucp710().with_friction_variant(crate::friction::FrictionVariant::Regularised);
        let te = m.machine.te;
        let x_ref = vec![0.0, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4];
        let inp = AxisInput {
            axis: AxisId::Y,
            x_ref: &x_ref,
            kp: Schedule::Const(1.0),
            kf: Schedule::Const(0.0),
            kg: Schedule::Const(1.0),
        };
        let r = simulate_axis(&m, te, &inp, DriveOptions::default()).unwrap();
        assert!(r.x[5] > 0.0 && r.x[5] < 1e-4 * 1.5, "{:?}", r.x);
        let stiction = simulate_axis(&Machine::mikron_ucp710(), te, &inp, DriveOptions::default()).unwrap();
        assert!(stiction.x.iter().all(|&x| x == 0.0), "{:?}", stiction.x);
    }

    #[test]
    fn friction_law_is_odd_for_every_axis() {
        // (A.9) and Fig A.3: the law is symmetric, i_fr(−V) = −i_fr(V), so the
        // viscous part grows with speed in both directions.
        let m = Machine::mikron_ucp710();
        for axis in AxisId::ALL {
            let d = AxisDrive::new(&m, axis, m.machine.te, DriveOptions::default()).unwrap();
            let f = &m.axis(axis).friction;
            for v in [1e-9, 0.01, 0.3, 1.0, 5.0, 15.0, 30.0] {
                let omega = v / d.fr_vel;
                let (pos, neg) = (d.friction_current(omega), d.friction_current(-omega));
                assert_eq!(pos.to_bits(), (-neg).to_bits(), "{axis:?} at V = {v}");
                let law = f.a * (f.b * v).exp() + f.c * (f.d * v).exp();
                assert!((pos - law).abs() <= 1e-12 * law.abs(), "{axis:?} at V = {v}: {pos} vs {law}");
            }
            // Both branches meet ±i_0 = ±(a + c) at V = 0±.
            assert!((d.friction_current(-1e-12) + f.i0).abs() < 2e-3, "{axis:?}");
        }
        // The Y axis at ±30 m/min: 2.21 A of friction in both directions.
        let d = AxisDrive::new(&m, AxisId::Y, m.machine.te, DriveOptions::default()).unwrap();
        let w = 30.0 / d.fr_vel;
        assert!((d.friction_current(-w) + 2.2123).abs() < 1e-3, "{}", d.friction_current(-w));
    }

    #[test]
    fn te_must_be_multiple_of_velocity_period() {
        let m = Machine::mikron_ucp710();
        assert!(AxisDrive::new(&m, AxisId::Y, 0.0061, DriveOptions::default()).is_err());
        assert!(AxisDrive::new(&m, AxisId::Y, 0.001, DriveOptions::default()).is_ok());
    }
}
