"""Plain Python/NumPy reference of the axis-drive simulation (rust/src/drive.rs).

Kept for three reasons: the speed ratio of the Rust core (benchmarks/bench_drive.py),
an independent cross-check of the Rust implementation (tests/test_drive_reference.py)
and the drive of the plain NumPy OGA(b) reference (benchmarks/reference_oga_b.py).
Same equations, same order of operations; no Rust involved.

The state of an axis is a plain tuple (x, omega, i, vel_int, cur_int, u_prev,
ref_prev, stuck, speed_history, fc, ref_dir, v_ref_prev), so a search copies it
for free at a decision instant; speed_history holds the speeds of the last
`delay` velocity steps (the speed-feedback dead time of the velocity PI, oldest
first); fc is the friction-compensation current pulse, ref_dir the sign of the
last nonzero setpoint velocity and v_ref_prev the previous setpoint velocity.

Friction laws (rust/src/friction.rs): "stiction" is (A.9) with a stick state,
"regularised" has none and a straight line through |V| < band, integrated
implicitly inside the band.
"""

from __future__ import annotations

import math

import numpy as np


class ReferenceDrive:
    def __init__(
        self, machine, axis: str, te: float, friction: bool = True, saturate: bool = True, gravity: bool = True
    ):
        d = machine.data
        h = d["machine"]
        a = d["axes"][axis]
        self.te = te
        self.n_vel = round(te / h["velocity_loop_period"])
        self.n_cur = round(h["velocity_loop_period"] / h["current_loop_period"])
        tv, tc = h["velocity_loop_period"], h["current_loop_period"]
        self.ramp = min(max(round(min(h["fine_interpolation_time"], te) / tv), 1), self.n_vel)
        self.delay = round(a["velocity_pi"].get("feedback_delay", 0.0) / tv)
        lin = a["kind"] == "linear"
        tr = a["mechanics"]["transmission"]
        self.kc = 2 * math.pi / tr if lin else tr * math.pi / 180
        self.kpv = a["velocity_pi"]["kp"]
        self.kiv_tv = a["velocity_pi"]["kp"] / a["velocity_pi"]["ti"] * tv
        self.kpc = a["current_pi"]["kp"]
        self.kic_tc = a["current_pi"]["kp"] / a["current_pi"]["ti"] * tc
        m = a["motor"]
        self.r, self.ke = m["r"], m["ke"]
        self.decay = math.exp(-m["r"] * tc / m["l"])
        self.elec_gain = (1.0 - self.decay) / m["r"]
        self.kpc_plus_kic_tc = self.kpc + self.kic_tc
        self.half_tc_per_kc = 0.5 * tc / self.kc
        self.acc_tc = tc * m["kt"] / a["mechanics"]["inertia"]
        self.tc = tc
        f = a["friction"]
        self.fr = (f["a"], f["b"], f["c"], f["d"], f["i0"])
        self.fr_vel = (60 / 1000 if lin else 60 / 360) / self.kc
        self.regularised = friction and f.get("law", "stiction") == "regularised"
        self.band_w = f.get("band", 0.01) / self.fr_vel
        slope = self._sliding(f.get("band", 0.01)) / self.band_w
        self.band_implicit = 1.0 / (1.0 + self.acc_tc * slope)
        fc = a.get("friction_compensation", {})
        self.fc_on = friction and fc.get("enabled", False) and fc.get("amplitude", 0.0) > 0.0
        self.fc_amp = fc.get("amplitude", 0.0)
        self.fc_decay = math.exp(-tv / fc.get("decay", 0.01))
        self.fc_acc_ref = fc.get("accel_ref", 0.0) * (1000.0 if lin else 180.0 / math.pi)
        self.ig = a["mechanics"]["gravity_current"] if gravity else 0.0
        self.limit = np.array([[r[0] * 2 * math.pi / 60, r[1] / m["kt"]] for r in a["current_limit"]["torque_speed"]])
        self.friction, self.saturate = friction, saturate

    def ilim(self, w):
        return float(np.interp(abs(w), self.limit[:, 0], self.limit[:, 1]))

    def _sliding(self, v):
        a, b, c, d, _ = self.fr
        return a * math.exp(b * v) + c * math.exp(d * v) if v >= 0 else -a * math.exp(-b * v) - c * math.exp(-d * v)

    def fric(self, w):
        return self._sliding(w * self.fr_vel)

    def rest_state(self, x0: float) -> tuple:
        """At rest at `x0`, integrators preloaded with the gravity current."""
        return (
            x0,
            0.0,
            self.ig,
            self.ig,
            self.r * self.ig,
            0.0,
            x0,
            self.friction and not self.regularised,
            (0.0,) * self.delay,
            0.0,
            0.0,
            0.0,
        )

    def step(
        self, state: tuple, x_ref: float, kp: float, kf: float, kg: float
    ) -> tuple[tuple, tuple[float, float, float]]:
        """Position-loop instant k: U_k from x_k and the setpoint, then the
        interval to k+1. Returns the new state and the interval's current
        statistics (max |I|, max |ΔI| (2.32), max |I|/I^max(V_m) (2.36))."""
        x, w, i, vint, cint, u_prev, ref_prev, stuck, past, fc, ref_dir, v_ref_prev = state
        hist = list(past)
        i0 = self.fr[4]
        imax = dimax = umax = 0.0
        vff = (x_ref - ref_prev) / self.te
        if self.fc_on:
            if vff != 0.0:
                sign = math.copysign(1.0, vff)
                if ref_dir != 0.0 and sign != ref_dir:
                    acc = (vff - v_ref_prev) / self.te
                    scale = min(abs(acc) / self.fc_acc_ref, 1.0) if self.fc_acc_ref > 0 else 1.0
                    fc = sign * self.fc_amp * scale
                ref_dir = sign
            v_ref_prev = vff
        u = kg * (kp * 1000 / 60 * (x_ref - x) + kf * vff)
        for mstep in range(1, self.n_vel + 1):
            frac = 1.0 if mstep >= self.ramp else mstep / self.ramp
            cmd = u_prev + (u - u_prev) * frac
            if self.delay:
                fb = hist.pop(0)
                hist.append(w)
            else:
                fb = w
            ev = cmd * self.kc - fb
            unc = self.kpv * ev + vint + self.kiv_tv * ev
            iref = unc
            lim = self.ilim(w)
            inv_lim = 1.0 / lim
            if self.fc_on:
                iref += fc
                fc *= self.fc_decay
                if abs(fc) < 1e-9:
                    fc = 0.0
            requested = iref
            if self.saturate:
                iref = min(max(iref, -lim), lim)
            if iref == requested or (requested > iref) != (ev > 0):
                vint += self.kiv_tv * ev
            in_band = self.regularised and abs(w) < self.band_w
            fr_sliding = self.fric(w) if (self.friction and not stuck and not in_band) else 0.0
            for _ in range(self.n_cur):
                ei = iref - i
                # (kpc + kic) e + integrator before its update = kpc e + integrator after it;
                # i_inf + (i - i_inf) decay with i_inf = (volt - ke w) / r, regrouped as in rust/src/drive.rs.
                volt = self.kpc_plus_kic_tc * ei + cint
                cint += self.kic_tc * ei
                i_new = self.elec_gain * (volt - self.ke * w) + self.decay * i
                di = abs(i_new - i)
                i = i_new
                drive = i - self.ig
                w_old = w
                if self.regularised:
                    if abs(w_old) < self.band_w:
                        w = (w_old + self.acc_tc * drive) * self.band_implicit
                    else:
                        fr = fr_sliding if ((w_old > 0) == (fr_sliding > 0) and fr_sliding != 0.0) else self.fric(w_old)
                        w = w_old + self.acc_tc * (drive - fr)
                elif self.friction and stuck:
                    if abs(drive) > i0:
                        stuck = False
                        w = self.acc_tc * (drive - math.copysign(i0, drive))
                else:
                    if not self.friction:
                        fr = 0.0
                    elif w_old == 0.0 or (w_old > 0) != (fr_sliding > 0):
                        fr = self.fric(w_old)
                    else:
                        fr = fr_sliding
                    new = w + self.acc_tc * (drive - fr)
                    if self.friction and new != 0 and (new > 0) != (w_old > 0) and w_old != 0:
                        w = 0.0
                        stuck = abs(drive) <= i0
                    else:
                        w = new
                x += (w_old + w) * self.half_tc_per_kc
                ia = abs(i)
                if ia > imax:
                    imax = ia
                if di > dimax:
                    dimax = di
                if ia * inv_lim > umax:
                    umax = ia * inv_lim
        return (x, w, i, vint, cint, u, x_ref, stuck, tuple(hist), fc, ref_dir, v_ref_prev), (imax, dimax, umax)

    def simulate(self, x_ref, kp, kf, kg):
        """Whole trajectory from rest at x_ref[0]; actual positions x_0..x_{N-1}."""
        st = self.rest_state(x_ref[0])
        out = [st[0]]
        for k in range(len(x_ref) - 1):
            st, _ = self.step(st, x_ref[k], kp[k], kf[k], kg[k])
            out.append(st[0])
        return np.array(out)
