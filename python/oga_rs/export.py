"""Per-sample gain tables for a CNC integrator (``oga export``).

One row per position-loop sample k (t = k·Te from the start of the
trajectory) and one column per axis and gain: ``kp_<axis>`` (K^P, m/min/mm;
rotary rad/min/mrad), ``kf_<axis>`` (K^F, feed-forward fraction, unitless) and
``kg_<axis>`` (K^global multiplier of both, unitless; the applied gains are
K^P·K^global and K^F·K^global). CSV carries the units and Te in ``#`` header
comments; JSON in a ``metadata`` object next to ``samples`` (one object per
row).
"""

from __future__ import annotations

import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from .machine import ALL_AXES

__all__ = ["GAIN_UNITS", "export_gains", "gain_table"]

GAIN_UNITS = {
    "k": "position-loop sample index",
    "t": "s",
    "kp": "m/min/mm (linear axes), rad/min/mrad (rotary axes)",
    "kf": "1 (feed-forward fraction)",
    "kg": "1 (K^global multiplier; applied gains K^P*K^global, K^F*K^global)",
}


def _schedule_axes(schedule: pl.DataFrame) -> list[str]:
    return [c[3:] for c in schedule.columns if c.startswith("kp_")]


def gain_table(result: Any, axes: Sequence[str] | None = None) -> tuple[pl.DataFrame, float]:
    """The per-sample gain table of a result.

    Parameters
    ----------
    result : SearchResult
        A search result (its ``schedule``).
    axes : sequence of str, optional
        Axes to include, in this order (default: the schedule's axes). An axis
        that is not in the schedule is a ``ValueError``.

    Returns
    -------
    table : polars.DataFrame
        ``k`` (sample index), ``t`` (s), then ``kp_<axis>`` (K^P, m/min/mm;
        rotary rad/min/mrad), ``kf_<axis>`` and ``kg_<axis>`` (unitless) per axis.
    te : float
        Sampling period of the schedule, s (NaN for a single sample).
    """
    sched = result.schedule
    have = _schedule_axes(sched)
    if axes is None:
        axes = have
    else:
        for a in axes:
            if a not in ALL_AXES:
                raise ValueError(f"unknown axis {a!r} (expected one of {', '.join(ALL_AXES)})")
            if a not in have:
                raise ValueError(f"axis {a} has no gain schedule in this result (scheduled axes: {', '.join(have)})")
    t = sched["t"].to_numpy().astype(np.float64)
    te = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    cols: dict[str, Any] = {"k": np.arange(len(t), dtype=np.int64), "t": t}
    for a in axes:
        for g in ("kp", "kf", "kg"):
            c = f"{g}_{a}"
            cols[c] = sched[c].to_numpy().astype(np.float64) if c in sched.columns else np.ones(len(t))
    return pl.DataFrame(cols), te


def _metadata(result: Any, table: pl.DataFrame, te: float, case: str | None) -> dict[str, Any]:
    axes = [c[3:] for c in table.columns if c.startswith("kp_")]
    return {
        "format": "oga-rs gain schedule 1",
        "case": case,
        "method": result.method,
        "gains": result.gains,
        "te_s": te,
        "samples": table.height,
        "axes": axes,
        "columns": table.columns,
        "units": {c: GAIN_UNITS[c.split("_")[0]] for c in table.columns},
        "mean_abs_eps_c_um": float(result.metrics.get("mean_abs_um", float("nan"))),
    }


def export_gains(
    result: Any,
    path: str | Path | None = None,
    format: str = "csv",
    *,
    axes: Sequence[str] | None = None,
    overwrite: bool = False,
    case: str | None = None,
) -> Path | str:
    """Write the per-sample gain table of a result as CSV or JSON.

    Parameters
    ----------
    result : SearchResult or path
        A search result or a saved result folder.
    path : path, optional
        Output file; ``None`` returns the text instead.
    format : {"csv", "json"}
        CSV carries the units and Te in ``#`` header comments, JSON in a
        ``metadata`` object next to ``samples``.
    axes : sequence of str, optional
        Axes to export (default: every scheduled axis).
    overwrite : bool
        Replace an existing file (``FileExistsError`` otherwise).
    case : str, optional
        Case name recorded in the metadata.

    Returns
    -------
    pathlib.Path or str
        The file written, or the text when ``path`` is ``None``. Gains: K^P in
        m/min/mm (rotary rad/min/mrad), K^F and K^global unitless; t in s.
    """
    from .search import SearchResult

    if isinstance(result, (str, Path)):
        result = SearchResult.load(result)
    fmt = format.lower()
    if fmt not in ("csv", "json"):
        raise ValueError(f"export format must be 'csv' or 'json', got {format!r}")
    table, te = gain_table(result, axes)
    meta = _metadata(result, table, te, case)
    if fmt == "csv":
        buf = io.StringIO()
        buf.write(f"# {meta['format']}: {meta['method']} ({meta['gains']}){' case ' + case if case else ''}\n")
        buf.write(f"# Te = {te:.9g} s; {table.height} position-loop samples; row k applies at t = k*Te\n")
        buf.write(f"# axes: {', '.join(meta['axes'])}\n")
        buf.write("# units: " + "; ".join(f"{g} {u}" for g, u in GAIN_UNITS.items()) + "\n")
        buf.write(table.write_csv(float_precision=None))
        text = buf.getvalue()
    else:
        text = json.dumps({"metadata": meta, "samples": table.to_dicts()}, indent=1)
    if path is None:
        return text
    p = Path(path)
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True (--overwrite) to replace it")
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(p)
    return p
