"""Friction at reversals: the circular quadrant-glitch test and the tuning of
the CNC's friction compensation (rust/src/friction.rs).

The circular test is the one CNC builders run to tune their friction
(quadrant-error) compensation: a circle at constant feed in a plane of two
axes, say Y-Z, or Y-A. Each axis reverses at two quadrant transitions; with
friction (A.9) the reversing axis sticks and the tool leaves the circle for a
moment (the quadrant glitch). The glitch of one axis is measured here as the
peak, in a window after each of its setpoint reversals, of the tracking error
that friction adds to the frictionless drive's: |e_k − e_k^lin| with
e = x_ref − x. Compensation pulses remove it; too strong a pulse overshoots
and shows in the same number with the other sign.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from .machine import Machine
from .simulation import simulate

__all__ = [
    "GLITCH_WINDOW_S",
    "TEST_KF",
    "TEST_KP",
    "GlitchResult",
    "TunedAxis",
    "circle_setpoints",
    "quadrant_glitch_test",
    "reversal_glitch",
    "reversal_instants",
    "tune_compensation",
]

#: Gains of the circular test: Table 3.2's best fixed gains (r0 of the thesis),
#: X as Y and C as A.
TEST_KP = {"X": 1.2, "Y": 1.2, "Z": 1.8, "A": 1.0, "C": 1.0}
TEST_KF = {"X": 0.9, "Y": 0.9, "Z": 0.8, "A": 0.9, "C": 0.9}
#: Window after a reversal in which the glitch is measured, s.
GLITCH_WINDOW_S = 0.15


def circle_setpoints(
    machine: Machine,
    plane: Sequence[str] = ("Y", "Z"),
    radius: float = 10.0,
    feed: float = 3.0,
    ramp_s: float = 0.3,
    settle_s: float = 0.2,
) -> pl.DataFrame:
    """Setpoints of the circular test: two axes on a circle at constant feed.

    Parameters
    ----------
    machine : Machine
        The machine (its T_e).
    plane : sequence of two str
        The two axes (first one on the cosine); a rotary axis takes
        ``radius`` in degrees and the same angular rate.
    radius : float
        Circle radius, mm (deg for a rotary axis).
    feed : float
        Feed on the circle, m/min (the thesis's parts run at 3 m/min).
    ramp_s : float
        Smooth start of the angular rate from rest, s.
    settle_s : float
        Time at rest after the circle, s.

    Returns
    -------
    polars.DataFrame
        ``t`` (s) and the machine's axes ``X, Y, Z, A, C`` (or ``B`` for
        ``A``; mm, deg; the axes off the plane at
        0) and ``theta`` (rad). The circle starts just after a reversal of
        the second axis, so each axis reverses twice at full feed: the first
        at theta = pi and 2 pi, the second at 3 pi/2 and 5 pi/2.
    """
    joints = machine.axes
    if len(plane) != 2 or plane[0] == plane[1] or any(a not in joints for a in plane):
        raise ValueError(f"plane must name two different axes of {joints}, got {tuple(plane)}")
    if not (radius > 0 and feed > 0 and ramp_s > 0 and settle_s >= 0):
        raise ValueError("radius, feed and ramp_s must be > 0 and settle_s >= 0")
    te = machine.te
    omega = feed * 1000.0 / 60.0 / radius  # rad/s
    theta0 = 0.5 * math.pi + 0.1
    theta_end = 2.5 * math.pi + 0.6
    # Angular rate omega·min(s(t/ramp_s), s((t_end − t)/ramp_s)), smoothstep s
    # (each ramp costs omega·ramp_s/2 of angle), summed at Te.
    t_end = ramp_s + (theta_end - theta0) / omega
    t = np.arange(int(math.ceil((t_end + settle_s) / te)) + 1) * te

    def smooth(u):
        u = np.clip(u, 0.0, 1.0)
        return u * u * (3.0 - 2.0 * u)

    rate = omega * np.minimum(smooth(t / ramp_s), smooth((t_end - t) / ramp_s))
    theta = theta0 + np.concatenate([[0.0], np.cumsum(rate[1:]) * te])
    cols = {a: np.zeros(t.size) for a in joints}
    cols[plane[0]] = radius * np.cos(theta)
    cols[plane[1]] = radius * np.sin(theta)
    return pl.DataFrame({"t": t, **cols, "theta": theta})


def _test_gains(machine: Machine, axis: str) -> tuple[float, float]:
    """(K^P, K^F) of the tests: Table 3.2's, or the machine's nominal gains
    for an axis the table does not have (B of a B/C machine)."""
    g = machine.axis(axis)["gains"]
    kp = TEST_KP[axis] if axis in TEST_KP else g["kp_nominal"]
    kf = TEST_KF[axis] if axis in TEST_KF else g["kf_nominal"]
    return float(kp), float(kf)


def reversal_instants(x: np.ndarray) -> np.ndarray:
    """Samples k where the setpoint velocity (x_k − x_{k−1}) changes sign
    against the last nonzero one (the compensation's trigger).

    Parameters
    ----------
    x : numpy.ndarray
        Setpoints of one axis per sample, mm (deg).

    Returns
    -------
    numpy.ndarray of int
        The reversal samples, in order.
    """
    v = np.diff(x, prepend=x[0])
    out, last = [], 0.0
    for k, vk in enumerate(v):
        if vk != 0.0:
            s = math.copysign(1.0, vk)
            if last != 0.0 and s != last:
                out.append(k)
            last = s
    return np.asarray(out, dtype=int)


@dataclass
class GlitchResult:
    """Quadrant glitch of one axis on one test run.

    Attributes
    ----------
    axis : str
        The axis.
    glitch : float
        Worst peak |e − e_lin| after a reversal, mm (deg).
    per_reversal : list of float
        The peak after each reversal, mm (deg).
    reversals : list of int
        The reversal samples (:func:`reversal_instants`).
    """

    axis: str
    glitch: float  #: worst peak |e − e_lin| after a reversal, mm (deg)
    per_reversal: list[float] = field(default_factory=list)
    reversals: list[int] = field(default_factory=list)


def reversal_glitch(
    machine: Machine,
    setpoints: pl.DataFrame,
    axis: str,
    kp: float | None = None,
    kf: float | None = None,
    linear: pl.DataFrame | None = None,
) -> GlitchResult:
    """Glitch of `axis` on `setpoints`: the peak of |e_k − e_k^lin| (mm or deg)
    in :data:`GLITCH_WINDOW_S` after each setpoint reversal of the axis,
    e = x_ref − x, e^lin the same drive without friction.

    Parameters
    ----------
    machine : Machine
        The machine (its friction law and compensation as they are).
    setpoints : polars.DataFrame
        The test's setpoints (:func:`circle_setpoints`).
    axis : str
        The axis whose glitch is measured.
    kp, kf : float, optional
        K^P (m/min/mm, rotary rad/min/mrad) and K^F of the test; default
        Table 3.2's (:data:`TEST_KP`, :data:`TEST_KF`).
    linear : polars.DataFrame, optional
        The frictionless response, when the caller already has it.

    Returns
    -------
    GlitchResult
        The worst peak and the peak after each reversal, mm (deg).
    """
    kp = _test_gains(machine, axis)[0] if kp is None else kp
    kf = _test_gains(machine, axis)[1] if kf is None else kf
    r = simulate(machine, setpoints, kp={axis: kp}, kf={axis: kf}, axes=(axis,))
    if linear is None:
        linear = simulate(machine, setpoints, kp={axis: kp}, kf={axis: kf}, axes=(axis,), friction=False)
    d = r[f"{axis}_err"].to_numpy() - linear[f"{axis}_err"].to_numpy()
    rev = reversal_instants(setpoints[axis].to_numpy())
    w = int(round(GLITCH_WINDOW_S / machine.te))
    peaks = [float(np.abs(d[k : k + w + 1]).max()) for k in rev]
    return GlitchResult(axis, max(peaks) if peaks else 0.0, peaks, rev.tolist())


@dataclass
class TunedAxis:
    """The tuned friction-compensation pulse of one axis.

    Attributes
    ----------
    axis : str
        The axis.
    amplitude : float
        Pulse amplitude a_fc, A.
    decay : float
        Pulse decay time t_fc, s.
    glitch_off, glitch_on : float
        Quadrant glitch without compensation and with the tuned pulse, mm (deg).
    evaluations : int
        Glitch simulations the tuning ran.
    """

    axis: str
    amplitude: float  #: a_fc, A
    decay: float  #: t_fc, s
    glitch_off: float  #: glitch without compensation, mm (deg)
    glitch_on: float  #: glitch with the tuned pulse, mm (deg)
    evaluations: int


def _with_pulse(machine: Machine, axis: str, amplitude: float, decay: float) -> Machine:
    return machine.with_values(
        {
            f"axes.{axis}.friction_compensation.enabled": True,
            f"axes.{axis}.friction_compensation.amplitude": amplitude,
            f"axes.{axis}.friction_compensation.decay": decay,
        }
    )


def tune_compensation(
    machine: Machine,
    axes: Sequence[str] | None = None,
    radius: float = 10.0,
    feed: float = 3.0,
    amplitudes: Sequence[float] | None = None,
    decays: Sequence[float] = (0.004, 0.008, 0.016, 0.032, 0.064, 0.128, 0.256, 0.512, 1.024),
    gains: Mapping[str, tuple[float, float]] | None = None,
) -> dict[str, TunedAxis]:
    """Pick the friction-compensation pulse (a_fc, t_fc) of each axis that
    minimises its quadrant glitch on the circular test.

    A grid over `amplitudes` (A; default 15 steps of i_0/5 up to 3 i_0 of
    the axis) and `decays` (s), then a finer grid around the best cell
    (amplitude in steps of a quarter of the coarse step, decay by factors
    2^±1/4, 2^±1/2). The friction jump at a reversal is 2 i_0, so the best
    amplitude comes out near it.
    The stick state of (A.9) is the machine's own; call this on a stiction
    machine. Deterministic.

    Parameters
    ----------
    machine : Machine
        The machine; its friction law is used as it is.
    axes : sequence of str, optional
        Axes to tune (default: every axis of the machine).
    radius, feed : float
        Circle radius (mm, deg for rotary axes) and feed (m/min).
    amplitudes, decays : sequence of float, optional
        Coarse grid, A and s.
    gains : mapping of str to (float, float), optional
        ``{axis: (K^P, K^F)}`` of the test; default Table 3.2's (the
        machine's nominal gains for an axis the table does not have, e.g. B).

    Returns
    -------
    dict of str to TunedAxis
        The pulse and the glitch without and with it (mm or deg), per axis.
    """
    out = {}
    for axis in machine.axes if axes is None else axes:
        other = "Y" if axis != "Y" else "Z"
        sp = circle_setpoints(machine, (axis, other), radius=radius, feed=feed)
        kp, kf = (gains or {}).get(axis, _test_gains(machine, axis))
        base = machine.with_values({f"axes.{axis}.friction_compensation.enabled": False})
        linear = simulate(base, sp, kp={axis: kp}, kf={axis: kf}, axes=(axis,), friction=False)
        off = reversal_glitch(base, sp, axis, kp, kf, linear).glitch
        i0 = float(machine.axis(axis)["friction"]["i0"])
        amps = list(amplitudes) if amplitudes is not None else [3.0 * i0 * k / 15 for k in range(1, 16)]
        evals = 0

        def glitch(a: float, t: float) -> float:
            nonlocal evals
            evals += 1
            # called only inside this iteration of the axis loop, so the loop variables are the current ones
            return reversal_glitch(_with_pulse(base, axis, a, t), sp, axis, kp, kf, linear).glitch  # noqa: B023

        best = (off, 0.0, decays[0])
        for t in decays:
            for a in amps:
                g = glitch(a, t)
                if g < best[0]:
                    best = (g, a, t)
        if best[1] > 0.0:
            step = (amps[1] - amps[0]) if len(amps) > 1 else best[1] / 4
            for t in (best[2] * 2 ** (k / 4) for k in (-2, -1, 0, 1, 2)):
                for a in (best[1] + step * k / 4 for k in range(-3, 4)):
                    if a > 0.0:
                        g = glitch(a, t)
                        if g < best[0]:
                            best = (g, a, t)
        g, a, t = best
        out[axis] = TunedAxis(axis, float(a), float(t), off, g, evals)
    return out


def quadrant_glitch_test(
    machine: Machine,
    plane: Sequence[str] = ("Y", "Z"),
    radius: float = 10.0,
    feed: float = 3.0,
    gains: Mapping[str, tuple[float, float]] | None = None,
    friction: bool = True,
) -> pl.DataFrame:
    """The circular test: radial error of the actual path on the circle.

    Parameters
    ----------
    machine : Machine
        The machine.
    plane : sequence of two str
        The two axes of the circle (:func:`circle_setpoints`).
    radius, feed : float
        Circle radius (mm, deg for rotary axes) and feed (m/min).
    gains : mapping of str to (float, float), optional
        ``{axis: (K^P, K^F)}`` of the test; default Table 3.2's.
    friction : bool
        Simulate the drives with friction.

    Returns
    -------
    polars.DataFrame
        ``t`` (s), ``theta`` (rad, setpoint angle) and ``radial_err``
        (actual radius − radius, µm; mm and deg are combined as plane
        coordinates), plus the simulated response columns.
    """
    sp = circle_setpoints(machine, plane, radius=radius, feed=feed)
    kp = {a: (gains or {}).get(a, _test_gains(machine, a))[0] for a in plane}
    kf = {a: (gains or {}).get(a, _test_gains(machine, a))[1] for a in plane}
    r = simulate(machine, sp, kp=kp, kf=kf, axes=tuple(plane), friction=friction)
    p, q = (r[a].to_numpy() for a in plane)
    radial = (np.hypot(p, q) - radius) * 1e3
    return r.with_columns(pl.Series("theta", sp["theta"].to_numpy()), pl.Series("radial_err", radial))
