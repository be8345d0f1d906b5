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
