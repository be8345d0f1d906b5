//! The drive's velocity step in the plain order of its equations, as written
//! before the fast loop of [`super::AxisDrive::velocity_step`] regrouped them:
//! the reference that bounds what the regrouping changes (tests: ≤ 1e-12 mm)
//! and the baseline of its speed-up (examples/bench_drive.rs, same process).
//!
//! The steps the fast loop did not regroup (velocity PI, compensation pulse,
//! clamp, anti-windup, sliding friction) are repeated here on purpose, so
//! that the reference reads as one function in the order of the equations and
//! stays what it is when the fast loop changes; `duplicates` lists the pair.

use super::{AxisDrive, AxisInput, CurrentSink, CurrentStats, DriveOptions, DriveState, Gains};
use crate::errors::Result;
use crate::machine::{Machine, KP_TO_PER_SECOND};

impl AxisDrive {
    /// Current limit f(V_m)/K_t (2.36) by interpolation in the whole table.
    fn current_limit_plain(&self, omega: f64) -> f64 {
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

    /// [`AxisDrive::velocity_step`] in the plain order of the equations (the
    /// RL response through i_inf, the limit by table interpolation).
    #[inline]
    pub(super) fn velocity_step_plain<S: CurrentSink>(
        &self,
        st: &mut DriveState,
        u: f64,
        stats: &mut CurrentStats,
        sink: &mut S,
    ) {
        let omega_ref = u * self.kc;
        let ev = omega_ref - self.speed_feedback(st);
        let unclamped = self.kpv * ev + st.vel_int + self.kiv_tv * ev;
        // The limit f(V_m)/K_t is taken once per velocity step: V_m barely
        // changes within 125 µs, and the table lookup is the costliest part.
        let lim = self.current_limit_plain(st.omega);
        let inv_lim = 1.0 / lim;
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
            st.cur_int += self.kic_tc * ei;
            let voltage = self.kpc * ei + st.cur_int;
            // Exact RL response to a constant voltage and back EMF over T_c.
            let i_inf = (voltage - self.ke * st.omega) / self.r;
            let i_new = i_inf + (st.i - i_inf) * self.elec_decay;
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
            st.x += 0.5 * (omega_old + st.omega) * self.tc / self.kc;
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

    /// [`AxisDrive::step`] with the plain velocity step.
    pub fn step_plain(&self, st: &mut DriveState, x_ref: f64, g: Gains, stats: &mut CurrentStats) -> f64 {
        let vff = (x_ref - st.ref_prev) / self.te;
        self.note_setpoint_velocity(st, vff);
        let u = g.kg * (g.kp * KP_TO_PER_SECOND * (x_ref - st.x) + g.kf * vff);
        let u0 = st.u_prev;
        let inv = 1.0 / self.ramp_steps as f64;
        for m in 1..=self.n_vel {
            let frac = if m >= self.ramp_steps { 1.0 } else { m as f64 * inv };
            self.velocity_step_plain(st, u0 + (u - u0) * frac, stats, &mut ());
        }
        st.u_prev = u;
        st.ref_prev = x_ref;
        u
    }
}

/// Actual positions x_0..x_{N−1} of one axis from rest, with the plain step.
pub fn simulate_positions_plain(
    machine: &Machine,
    te: f64,
    inp: &AxisInput,
    options: DriveOptions,
) -> Result<Vec<f64>> {
    super::validate_input(inp)?;
    let drive = AxisDrive::new(machine, inp.axis, te, options)?;
    let mut st = drive.rest_state(inp.x_ref[0]);
    let mut x = Vec::with_capacity(inp.x_ref.len());
    x.push(st.x);
    for k in 0..inp.x_ref.len() - 1 {
        let g = Gains { kp: inp.kp.at(k), kf: inp.kf.at(k), kg: inp.kg.at(k) };
        drive.step_plain(&mut st, inp.x_ref[k], g, &mut CurrentStats::default());
        x.push(st.x);
    }
    Ok(x)
}
