"""Simulation of the nonlinear cascaded axis drives (thesis Ch.2 §1, App. A).

Units: positions mm (linear) / deg (rotary); velocities per second
(mm/s, deg/s), accelerations per s^2, jerks per s^3, currents A.
K^P in m/min/mm (rotary rad/min/mrad), K^F and K^global unitless.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal, overload

import numpy as np
import polars as pl

from . import _core
from .machine import AXES, Machine
from .setpoints import Setpoints, sample_period

__all__ = [
    "SETPOINT_COLUMNS",
    "response_frame",
    "sample_period",
    "setpoint_arrays",
    "simulate",
    "tracking_summary",
    "velocity_step_response",
]

GainSpec = None | float | Mapping[str, float | Sequence[float] | np.ndarray]

#: Columns a setpoint DataFrame must have on the bundled A/C machine (ARCHITECTURE.md);
#: ``B`` for ``A`` on a B/C machine (``("t", *machine.axes)``).
SETPOINT_COLUMNS = ("t", "X", "Y", "Z", "A", "C")


def _gain_arrays(
    spec: GainSpec,
    name: str,
    axes: Sequence[str],
    n: int,
    default: Mapping[str, float],
    joints: Sequence[str] = AXES,
) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    if spec is not None and not isinstance(spec, Mapping):
        try:
            value = float(spec)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(
                f"`{name}` must be a number or a mapping axis -> number/array, got {type(spec).__name__}"
            ) from None
        spec = {a: value for a in axes}
    spec = dict(spec or {})
    unknown = set(spec) - set(joints)
    if unknown:
        raise ValueError(f"`{name}`: unknown axis name(s) {sorted(unknown)} (expected {', '.join(joints)})")
    for a in axes:
        v = spec.get(a, default[a])
        arr = np.asarray(v, dtype=np.float64)
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        elif arr.shape != (n,):
            raise ValueError(f"`{name}` for axis {a}: schedule has {arr.size} values for {n} setpoints")
        out[a] = np.ascontiguousarray(arr)
    return out


def setpoint_arrays(
    setpoints: pl.DataFrame | Setpoints, axes: Sequence[str], joints: Sequence[str] = AXES
) -> tuple[list[str], np.ndarray, float, dict[str, np.ndarray]]:
    """Validated inputs of a simulation. Errors name the column and sample.

    Parameters
    ----------
    setpoints : polars.DataFrame or Setpoints
        ``t`` (s, uniform) and the joints (mm, deg).
    axes : sequence of str
        The axes to simulate.
    joints : sequence of str
        The machine's joints (:attr:`Machine.axes`; default ``X, Y, Z, A, C``).

    Returns
    -------
    axes : list of str
        The axes, validated.
    t : numpy.ndarray
        Time samples, s.
    te : float
        Sampling period, s.
    refs : dict of str to numpy.ndarray
        The five joint setpoint arrays, mm or deg.
    """
    sp = Setpoints.of(setpoints, joints)
    axes = list(axes)
    for a in axes:
        if a not in joints:
            raise ValueError(f"unknown axis name {a!r} (expected one of {', '.join(joints)})")
    if len(set(axes)) != len(axes):
        raise ValueError(f"`axes` repeats an axis: {axes}")
    t, te = sp.t, sp.te
    refs = {a: sp.column(a) for a in joints}
    return axes, t, te, refs


def response_frame(setpoints, t, refs, axes, results, kps, kfs, kgs) -> pl.DataFrame:
    """The response DataFrame of :func:`simulate` from the core's per-axis arrays.

    Parameters
    ----------
    setpoints : polars.DataFrame or Setpoints
        The setpoints (``s``, mm, is carried over when present).
    t : numpy.ndarray
        Time samples, s.
    refs : dict of str to numpy.ndarray
        Joint setpoints, mm or deg.
    axes : sequence of str
        The simulated axes.
    results : list of dict
        The core's arrays per simulated axis.
    kps, kfs, kgs : dict of str to numpy.ndarray
        The per-sample gains (K^P m/min/mm; K^F, K^global unitless).

    Returns
    -------
    polars.DataFrame
        The columns described in :func:`simulate`.
    """
    frame = setpoints.frame if isinstance(setpoints, Setpoints) else setpoints
    cols: dict[str, np.ndarray] = {"t": t}
    if "s" in frame.columns:
        cols["s"] = frame["s"].cast(pl.Float64).to_numpy()
    for a in refs:
        cols[a] = refs[a]
    for a, r in zip(axes, results):
        cols[a] = r["x"]
        cols[f"{a}_ref"] = refs[a]
        cols[f"{a}_err"] = refs[a] - r["x"]
        cols[f"{a}_vel"] = r["vel"]
        cols[f"{a}_acc"] = r["acc"]
        cols[f"{a}_jerk"] = r["jerk"]
        cols[f"{a}_cmd"] = r["command"]
        cols[f"{a}_i_max"] = r["i_abs_max"]
        cols[f"{a}_di_max"] = r["di_abs_max"]
        cols[f"{a}_i_util"] = r["i_util_max"]
        cols[f"kp_{a}"] = kps[a]
        cols[f"kf_{a}"] = kfs[a]
        cols[f"kg_{a}"] = kgs[a]
    return pl.DataFrame(cols)


@overload
def simulate(
    machine: Machine,
    setpoints: pl.DataFrame | Setpoints,
    kp: GainSpec = ...,
    kf: GainSpec = ...,
    kglobal: GainSpec = ...,
    axes: Sequence[str] | None = ...,
    *,
    friction: bool = ...,
    saturate_current: bool = ...,
    gravity: bool = ...,
    return_currents: Literal[False] = ...,
) -> pl.DataFrame: ...
@overload
def simulate(
    machine: Machine,
    setpoints: pl.DataFrame | Setpoints,
    kp: GainSpec = ...,
    kf: GainSpec = ...,
    kglobal: GainSpec = ...,
    axes: Sequence[str] | None = ...,
    *,
    friction: bool = ...,
    saturate_current: bool = ...,
    gravity: bool = ...,
    return_currents: Literal[True],
) -> tuple[pl.DataFrame, pl.DataFrame]: ...
def simulate(
    machine: Machine,
    setpoints: pl.DataFrame | Setpoints,
    kp: GainSpec = None,
    kf: GainSpec = None,
    kglobal: GainSpec = None,
    axes: Sequence[str] | None = None,
    *,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
    return_currents: bool = False,
) -> pl.DataFrame | tuple[pl.DataFrame, pl.DataFrame]:
    """Simulate the axis drives on position setpoints.

    Parameters
    ----------
    machine : Machine
        The machine description.
    setpoints : polars.DataFrame
        ``t`` (s, uniform) and the machine's joints :attr:`Machine.axes`
        (``X, Y, Z, A, C`` or ``X, Y, Z, B, C``; mm, deg).
    kp, kf, kglobal : float, mapping or None
        A number for every simulated axis, or a mapping axis → number or
        per-sample schedule (array of the setpoints' length). K^P in m/min/mm
        (rotary rad/min/mrad), K^F and K^global unitless. Defaults: the
        machine's nominal K^P, K^F (Table 3.3) and K^global = 1.
    axes : sequence of str, optional
        The axes to simulate; the others follow their setpoints exactly.
        Default: Y, Z and the tilt axis (A or B), the thesis's Y-Z-A set.
    friction : bool
        Coulomb + viscous friction (A.9, Table A.1).
    saturate_current : bool
        Current saturation (2.33).
    gravity : bool
        Gravity load of the vertical axis.
    return_currents : bool
        Also return the current trace at the current-loop rate.

    Returns
    -------
    response : polars.DataFrame
        ``t`` (s; and ``s``, mm), and per simulated axis ``a``: ``a`` actual
        position, ``a_ref`` setpoint (mm or deg), ``a_err`` = ref − actual (all mm or
        deg), ``a_vel``/``a_acc``/``a_jerk`` by the differences of (2.30)
        (mm or deg per s, s², s³), ``a_cmd`` the velocity command U (mm/s or
        deg/s), ``a_i_max``/``a_di_max`` the max |I| and max |ΔI| (A) over the
        interval ending at the sample at the current-loop rate, ``a_i_util``
        max |I|/I^max(V_m) (2.36, unitless), and the gains ``kp_a``, ``kf_a``,
        ``kg_a``. Axes not simulated carry their setpoint.
    currents : polars.DataFrame
        Only with ``return_currents=True``: ``t`` at the current-loop period
        T'_e (2.31), s, and one column ``I_a`` (A) per simulated axis.
    """
    joints = machine.axes
    if axes is None:
        axes = ("Y", "Z", machine.tilt_axis)
    axes, t, te, refs = setpoint_arrays(setpoints, axes, joints)
    n = t.size

    nominal_kp = {a: machine.axis(a)["gains"]["kp_nominal"] for a in joints}
    nominal_kf = {a: machine.axis(a)["gains"]["kf_nominal"] for a in joints}
    ones = {a: 1.0 for a in joints}
    kps = _gain_arrays(kp, "kp", axes, n, nominal_kp, joints)
    kfs = _gain_arrays(kf, "kf", axes, n, nominal_kf, joints)
    kgs = _gain_arrays(kglobal, "kglobal", axes, n, ones, joints)

    results = _core.simulate_axes(
        machine._core,
        te,
        axes,
        [refs[a] for a in axes],
        [kps[a] for a in axes],
        [kfs[a] for a in axes],
        [kgs[a] for a in axes],
        friction=friction,
        saturate_current=saturate_current,
        gravity=gravity,
        record_currents=return_currents,
    )
    response = response_frame(setpoints, t, refs, axes, results, kps, kfs, kgs)
    if not return_currents:
        return response
    tc = machine.data["machine"]["current_loop_period"]
    m = results[0]["current"].size if results else 0
    currents = pl.DataFrame({"t": t[0] + np.arange(m) * tc, **{f"I_{a}": r["current"] for a, r in zip(axes, results)}})
    return response, currents


def velocity_step_response(
    machine: Machine,
    axis: str,
    amplitude: float,
    te: float,
    duration: float,
    *,
    friction: bool = True,
    saturate_current: bool = True,
) -> np.ndarray:
    """Velocity-loop step response (the identification experiment of Ch.3 §1.2).

    A velocity command step of ``amplitude`` (m/min for linear axes, rpm for
    rotary) is applied at t = 0 directly to the velocity loop (position loop
    open). Returns the axis velocity in the unit of ``amplitude`` sampled every
    ``te`` seconds from 0 to ``duration`` inclusive (``duration/te + 1`` values).

    Parameters
    ----------
    machine : Machine
        The machine (its drive model).
    axis : str
        The axis.
    amplitude : float
        Velocity command step, m/min (rotary rpm).
    te : float
        Output sampling period, s.
    duration : float
        Record length, s.
    friction : bool
        Coulomb + viscous friction (A.9).
    saturate_current : bool
        Current saturation (2.33).

    Returns
    -------
    numpy.ndarray
        Axis velocity in the unit of ``amplitude``, ``duration/te + 1`` samples.
    """
    machine.check_axis(axis)
    return _core.velocity_step_response(
        machine._core,
        axis,
        float(amplitude),
        float(te),
        float(duration),
        friction=friction,
        saturate_current=saturate_current,
    )


def tracking_summary(machine: Machine, response: pl.DataFrame, axes: Sequence[str] | None = None) -> pl.DataFrame:
    """Per-axis tracking errors and constraint utilisation of a simulated response.

    Utilisation is max |value| / limit (1.0 = at the limit): velocity,
    acceleration and jerk by the (2.30) differences against Table 2.2, current
    against f(V_m)/K_t (2.36) and current increment against k_I·I^n (2.38).
    Tracking errors in µm (linear) or mdeg (rotary).

    Parameters
    ----------
    machine : Machine
        The machine (limits).
    response : polars.DataFrame
        A response of :func:`simulate`.
    axes : sequence of str, optional
        Axes to summarise (default: every simulated axis).

    Returns
    -------
    polars.DataFrame
        One row per axis: ``axis``, ``max_abs_err`` and ``rms_err`` (µm or
        mdeg), ``v_util``, ``a_util``, ``j_util``, ``i_util``, ``di_util``
        (unitless).
    """
    if axes is None:
        axes = [a for a in machine.axes if f"{a}_err" in response.columns]
    rows = []
    for a in axes:
        if f"{a}_err" not in response.columns:
            raise ValueError(f"axis {a} was not simulated in this response")
        v_max, a_max, j_max = machine.limits_internal(a)
        err = response[f"{a}_err"].to_numpy() * 1000.0
        rows.append(
            {
                "axis": a,
                "unit": "mdeg" if machine.axis(a)["kind"] == "rotary" else "µm",
                "max_abs_err": float(np.max(np.abs(err))),
                "rms_err": float(np.sqrt(np.mean(err**2))),
                "v_util": float(np.max(np.abs(response[f"{a}_vel"].to_numpy())) / v_max),
                "a_util": float(np.max(np.abs(response[f"{a}_acc"].to_numpy())) / a_max),
                "j_util": float(np.max(np.abs(response[f"{a}_jerk"].to_numpy())) / j_max),
                "i_util": float(np.max(response[f"{a}_i_util"].to_numpy())),
                "di_util": float(np.max(response[f"{a}_di_max"].to_numpy()) / machine.current_increment_limit(a)),
                "i_max_A": float(np.max(response[f"{a}_i_max"].to_numpy())),
            }
        )
    return pl.DataFrame(rows)
