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
from .machine import AXES, Machine
from .simulation import sample_period

KINDS = ("v", "a", "j", "i", "di")


def utilisation(machine: Machine, response: pl.DataFrame, axes: Sequence[str] | None = None) -> pl.DataFrame:
    """Per-sample utilisation: columns ``t`` and ``{axis}_{v,a,j,i,di}_util``."""
    if axes is None:
        axes = [a for a in AXES if f"{a}_i_util" in response.columns]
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
    """Count of samples above 1.0 and the worst value, per axis and constraint."""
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

    Relative rule (see ``rust/src/admissible.rs``): where K^F = 0 already
    violates a constraint (stick–slip jerk spikes with friction), a K^F is
    admissible while each constraint's utilisation stays
    ≤ max(1, its utilisation at K^F = 0 with the same K^P).

    ``search="scan"`` is the literal procedure (K^F = 0, step, 2·step, …;
    about 25 s for Y, Z, A on the thesis-like part); ``"bisect"`` (default,
    about 1.5 s) bisects the same grid and returns the same values when
    admissibility is monotone in K^F — the case without friction on the
    thesis-like part. With friction the stick–slip jerk spikes make it
    non-monotone: then ``"scan"`` is the procedure (2.42) and ``"bisect"``
    returns *a* boundary of the admissible set, not necessarily the first one.

    Returns ``(kf_max, table)`` with table columns ``kp, kf_max, binding``
    (the constraint violated at kf_max + step: v, a, j, i, di; null if
    ``kf_limit`` was reached), ``base_{v,a,j,i,di}_util`` (utilisation at
    K^F = 0) and ``simulations``.
    """
    if not isinstance(setpoints, pl.DataFrame):
        raise TypeError(f"`setpoints` must be a polars DataFrame, got {type(setpoints).__name__}")
    if axis not in AXES:
        raise ValueError(f"unknown axis name {axis!r} (expected one of {', '.join(AXES)})")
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
    order = ["kp", "kf_max", "binding"] + [f"base_{k}_util" for k in KINDS] + ["simulations"]
    table = pl.DataFrame({k: cols[k] for k in order}, schema_overrides={"binding": pl.Utf8})
    return float(value), table


def global_gain_max(kp_max: float, kf_max: float, kp_star: float, kf_star: float) -> float:
    """(4.4): K^global,max = min(K^P,max / K^P*, K^F,max / K^F*) (K^F* = 0 imposes no bound)."""
    return float(_core.global_gain_max(float(kp_max), float(kf_max), float(kp_star), float(kf_star)))
