"""Plain Python/NumPy reference of the axis-drive simulation (rust/src/drive.rs).

Kept for three reasons: the speed ratio of the Rust core (benchmarks/bench_drive.py),
an independent cross-check of the Rust implementation (tests/test_drive_reference.py)
and the drive of the plain NumPy OGA(b) reference (benchmarks/reference_oga_b.py).
Same equations, same order of operations; no Rust involved.

The state of an axis is a plain tuple (x, omega, i, vel_int, cur_int, u_prev,
ref_prev, stuck, speed_history), so a search copies it for free at a decision
instant; speed_history holds the speeds of the last `delay` velocity steps
(the speed-feedback dead time of the velocity PI, oldest first).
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
        self.acc_tc = tc * m["kt"] / a["mechanics"]["inertia"]
        self.tc = tc
        f = a["friction"]
        self.fr = (f["a"], f["b"], f["c"], f["d"], f["i0"])
        self.fr_vel = (60 / 1000 if lin else 60 / 360) / self.kc
        self.ig = a["mechanics"]["gravity_current"] if gravity else 0.0
        self.limit = np.array([[r[0] * 2 * math.pi / 60, r[1] / m["kt"]] for r in a["current_limit"]["torque_speed"]])
        self.friction, self.saturate = friction, saturate

    def ilim(self, w):
        return float(np.interp(abs(w), self.limit[:, 0], self.limit[:, 1]))

    def fric(self, w):
        a, b, c, d, _ = self.fr
        v = w * self.fr_vel
        return a * math.exp(b * v) + c * math.exp(d * v) if v >= 0 else -a * math.exp(b * v) - c * math.exp(-d * v)

    def rest_state(self, x0: float) -> tuple:
        """At rest at `x0`, integrators preloaded with the gravity current."""
        return (x0, 0.0, self.ig, self.ig, self.r * self.ig, 0.0, x0, self.friction, (0.0,) * self.delay)

    def step(
        self, state: tuple, x_ref: float, kp: float, kf: float, kg: float
    ) -> tuple[tuple, tuple[float, float, float]]:
        """Position-loop instant k: U_k from x_k and the setpoint, then the
        interval to k+1. Returns the new state and the interval's current
        statistics (max |I|, max |ΔI| (2.32), max |I|/I^max(V_m) (2.36))."""
        x, w, i, vint, cint, u_prev, ref_prev, stuck, past = state
        hist = list(past)
        i0 = self.fr[4]
        imax = dimax = umax = 0.0
        vff = (x_ref - ref_prev) / self.te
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
            if self.saturate:
                iref = min(max(iref, -lim), lim)
            if iref == unc or (unc > iref) != (ev > 0):
                vint += self.kiv_tv * ev
            fr_sliding = self.fric(w) if (self.friction and not stuck) else 0.0
            for _ in range(self.n_cur):
                ei = iref - i
                cint += self.kic_tc * ei
                volt = self.kpc * ei + cint
                iinf = (volt - self.ke * w) / self.r
                i_new = iinf + (i - iinf) * self.decay
                di = abs(i_new - i)
                i = i_new
                drive = i - self.ig
                w_old = w
                if self.friction and stuck:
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
                x += 0.5 * (w_old + w) * self.tc / self.kc
                ia = abs(i)
                if ia > imax:
                    imax = ia
                if di > dimax:
                    dimax = di
                if ia * inv_lim > umax:
                    umax = ia * inv_lim
        return (x, w, i, vint, cint, u, x_ref, stuck, tuple(hist)), (imax, dimax, umax)

    def simulate(self, x_ref, kp, kf, kg):
        """Whole trajectory from rest at x_ref[0]; actual positions x_0..x_{N-1}."""
        st = self.rest_state(x_ref[0])
        out = [st[0]]
        for k in range(len(x_ref) - 1):
            st, _ = self.step(st, x_ref[k], kp[k], kf[k], kg[k])
            out.append(st[0])
        return np.array(out)
