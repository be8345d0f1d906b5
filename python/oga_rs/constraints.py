"""Constraint utilisation of simulated responses (thesis (2.29)-(2.38)).

Utilisation is |value| / limit per sample (1.0 = at the limit): velocity,
acceleration and jerk by the differences (2.30) against Table 2.2, current
against f(V_m)/K_t (2.36), current increment against k_I·I^n (2.38).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import polars as pl

from . import _core
from .machine import ALL_AXES, Machine
from .simulation import sample_period

__all__ = ["KINDS", "global_gain_max", "kf_max", "reversal_instants", "utilisation", "violations"]

#: The constraints of a utilisation table: velocity, acceleration, jerk (2.30), current (2.36), current increment (2.38).
KINDS = ("v", "a", "j", "i", "di")


def utilisation(machine: Machine, response: pl.DataFrame, axes: Sequence[str] | None = None) -> pl.DataFrame:
    """Per-sample constraint utilisation of a simulated response (1.0 = at the limit).

    Parameters
    ----------
    machine : Machine
        Limits of Table 2.2 and the current limits (2.33)–(2.38).
    response : polars.DataFrame
        A response of :func:`oga_rs.simulate` (``t`` in s, positions in mm/deg,
        ``<axis>_i_util`` and ``<axis>_di_max``).
    axes : sequence of str, optional
        Axes to evaluate (default: every simulated axis).

    Returns
    -------
    polars.DataFrame
        ``t`` (s) and ``{axis}_{v,a,j,i,di}_util`` (unitless: |value| / limit,
        velocity, acceleration and jerk by (2.30), current (2.36), current
        increment (2.38)).
    """
    if axes is None:
        axes = [a for a in ALL_AXES if f"{a}_i_util" in response.columns]
    te = sample_period(response["t"].to_numpy())
    cols: dict[str, np.ndarray] = {"t": response["t"].to_numpy()}
    for a in axes:
        if f"{a}_i_util" not in response.columns:
            raise ValueError(f"axis {a} was not simulated in this response")
        u = _core.response_utilisation(
            machine._core,
            a,
            te,
            np.ascontiguousarray(response[a].to_numpy(), dtype=np.float64),
            np.ascontiguousarray(response[f"{a}_i_util"].to_numpy(), dtype=np.float64),
            np.ascontiguousarray(response[f"{a}_di_max"].to_numpy(), dtype=np.float64),
        )
        for i, kind in enumerate(KINDS):
            cols[f"{a}_{kind}_util"] = u[:, i]
    return pl.DataFrame(cols)


def violations(util: pl.DataFrame) -> pl.DataFrame:
    """Count of samples above 1.0 and the worst value, per axis and constraint.

    Parameters
    ----------
    util : polars.DataFrame
        The table of :func:`utilisation`.

    Returns
    -------
    polars.DataFrame
        One row per axis and constraint: ``axis, constraint, samples_over``
        (samples with utilisation > 1) and ``worst`` (largest utilisation, unitless).
    """
    rows = []
    for c in util.columns:
        if c == "t":
            continue
        axis, kind, _ = c.split("_")
        v = util[c].to_numpy()
        rows.append({"axis": axis, "constraint": kind, "worst": float(v.max()), "samples_over": int((v > 1.0).sum())})
    return pl.DataFrame(rows)


def kf_max(
    machine: Machine,
    setpoints: pl.DataFrame,
    axis: str,
    kp_values: Sequence[float] | np.ndarray | None = None,
    kf_step: float = 0.01,
    kf_limit: float = 3.0,
    friction: bool = True,
    *,
    saturate_current: bool = True,
    gravity: bool = True,
    search: str = "bisect",
) -> tuple[float, pl.DataFrame]:
    """Admissible K^F,max of one axis on a reference trajectory (thesis (2.41)–(2.43)).

    For each K^P of ``kp_values`` (default: the machine's K^P range, step 0.1),
    K^F is increased from 0 by ``kf_step`` until the simulated full-trajectory
    response (P + FFW, K^global = 1) violates a kinematic (2.29)/(2.30) or
    current (2.33)–(2.38) limit; K^F,max(K^P) is the last admissible value
    (``kf_limit`` if none violates) and K^F,max is the minimum over K^P (2.43).

    Relative rule (see ``rust/src/constraints.rs``, ``split_violation``):
    away from the *reversal instants* (samples whose (2.30) stencil may
    straddle a reversal or standstill of the simulated axis, or follow one
    within 50 ms + 3/(K^P·1000/60), see :func:`reversal_instants`) each constraint's utilisation must stay
    ≤ max(1, its utilisation at K^F = 0 with the same K^P) — exactly (2.42)
    when K^F = 0 is feasible. At the reversal instants, a kinematic limit that
    K^F = 0 already violates there (friction stick–slip: jerk spikes of
    several J^max whose size does not follow the gain) is not held against
    the candidate; elsewhere the same bound applies.

    ``search="scan"`` is the literal procedure (K^F = 0, step, 2·step, …;
    about 25 s for Y, Z, A on the thesis-like part); ``"bisect"`` (default,
    about 1.5 s) bisects the same grid and returns the same values when
    admissibility is monotone in K^F — on the thesis-like part the two agree
    for Y, Z and A with and without friction (with friction only since the
    reversal rule; the whole-trajectory comparison made it non-monotone).
    Where they could differ, ``"scan"`` is the procedure (2.42).

    Returns ``(kf_max, table)`` with table columns ``kp, kf_max, binding``
    (the constraint violated at kf_max + step: v, a, j, i, di; null if
    ``kf_limit`` was reached), ``base_{v,a,j,i,di}_util`` (worst utilisation
    at K^F = 0), ``base_reversal_{v,a,j}_util`` (the same at the reversal
    instants only), ``base_reversal_violations`` and ``reversal_violations``
    (reversal instants over a kinematic limit at K^F = 0 and at kf_max: the
    instants the rule excused) and ``simulations``.

    Parameters
    ----------
    machine : Machine
        The machine (drive, limits, K^P range of Table 3.1).
    setpoints : polars.DataFrame
        Reference trajectory: ``t`` (s) and the axis column (mm or deg).
    axis : str
        The axis.
    kp_values : sequence of float, optional
        K^P values, m/min/mm (rotary rad/min/mrad).
    kf_step : float
        Step of the K^F grid (unitless).
    kf_limit : float
        Largest K^F tried (unitless).
    friction : bool
        Coulomb + viscous friction (Table A.1).
    saturate_current : bool
        Current saturation (2.33).
    gravity : bool
        Gravity load of the vertical axis.
    search : {"bisect", "scan"}
        Bisection of the grid or the literal scan.

    Returns
    -------
    kf_max : float
        K^F,max of (2.43), unitless.
    table : polars.DataFrame
        Per K^P: ``kf_max``, ``binding`` and the columns described above
        (utilisations unitless, counts of instants).
    """
    if not isinstance(setpoints, pl.DataFrame):
        raise TypeError(f"`setpoints` must be a polars DataFrame, got {type(setpoints).__name__}")
    machine.check_axis(axis)
    for c in ("t", axis):
        if c not in setpoints.columns:
            raise ValueError(f"`setpoints` lacks column {c!r}")
    te = sample_period(setpoints["t"].to_numpy())
    if kp_values is None:
        lo, hi = machine.kp_range(axis)
        kp = np.round(np.arange(lo, hi + 1e-9, 0.1), 10)
    else:
        kp = np.asarray(kp_values, dtype=np.float64).ravel()
    x = np.ascontiguousarray(setpoints[axis].cast(pl.Float64).to_numpy())
    value, cols = _core.kf_max(
        machine._core,
        axis,
        te,
        x,
        np.ascontiguousarray(kp, dtype=np.float64),
        float(kf_step),
        float(kf_limit),
        friction=bool(friction),
        saturate_current=bool(saturate_current),
        gravity=bool(gravity),
        search=str(search),
    )
    order = (
        ["kp", "kf_max", "binding"]
        + [f"base_{k}_util" for k in KINDS]
        + [f"base_reversal_{k}_util" for k in KINDS[:3]]
        + ["base_reversal_violations", "reversal_violations", "simulations"]
    )
    table = pl.DataFrame({k: cols[k] for k in order}, schema_overrides={"binding": pl.Utf8})
    return float(value), table


REVERSAL_SETTLE_S = 0.05


def reversal_instants(x: np.ndarray, te: float, kp: float | None = None) -> np.ndarray:
    """Boolean mask of the reversal instants of an axis position ``x`` sampled
    at ``te`` (s): sample k when some first difference d_m = x_m − x_(m−1),
    m in [k − span, k + 1], has d_m·d_(m−1) ≤ 0 (d_0 = 0, rest before the
    start). span = 3 + ceil(settle / te): the (2.30) stencil plus the time the
    loops take to absorb the friction jump (A.9) at a reversal or standstill,
    settle = 0.05 s (velocity loop) + 3/(K^P·1000/60) for a P position loop of
    gain ``kp`` (m/min/mm; None for an RST loop: 0.05 s only). Same definition
    as the core's rule (rust/src/constraints.rs).

    Parameters
    ----------
    x : numpy.ndarray
        Axis positions, mm or deg.
    te : float
        Sampling period, s.
    kp : float, optional
        K^P of a P position loop, m/min/mm (``None``: an RST loop).

    Returns
    -------
    numpy.ndarray of bool
        True at the reversal instants, one value per sample.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    settle = REVERSAL_SETTLE_S + (0.0 if kp is None else 3.0 / (float(kp) * (1000.0 / 60.0)))
    span = 3 + max(int(np.ceil(settle / te - 1e-9)), 0)
    n = x.size
    d = np.zeros(n + 1)
    d[1:n] = np.diff(x)
    flag = np.zeros(n + 1, dtype=bool)  # flag[m]: d_m·d_(m−1) ≤ 0, m = 1..n−1
    flag[1:n] = d[1:n] * d[0 : n - 1] <= 0.0
    c = np.concatenate([[0], np.cumsum(flag)])  # c[m + 1] = flags up to m
    k = np.arange(n)
    lo, hi = np.maximum(k - span, 1), np.minimum(k + 1, n - 1)
    return (hi >= lo) & (c[np.maximum(hi, 0) + 1] - c[lo] > 0)


def global_gain_max(kp_max: float, kf_max: float, kp_star: float, kf_star: float) -> float:
    """(4.4): K^global,max = min(K^P,max / K^P*, K^F,max / K^F*).

    Parameters
    ----------
    kp_max : float
        K^P,max of Table 3.1, m/min/mm (rotary rad/min/mrad).
    kf_max : float
        K^F,max (unitless).
    kp_star : float
        The reference K^P*, same unit as ``kp_max``.
    kf_star : float
        The reference K^F* (0 imposes no bound).

    Returns
    -------
    float
        K^global,max, unitless.
    """
    return float(_core.global_gain_max(float(kp_max), float(kf_max), float(kp_star), float(kf_star)))
