"""Measured traces of one axis (a CNC's servo trace: CSV or Parquet), read and checked.

A trace is a table with named columns; a column's unit is written in its
header (``velocity[m/min]``, ``t [ms]``) or given by the caller, else it is
the default of its kind. Canonical columns and the units the package works in:

========== =============================================== ====================
column     meaning                                         unit after reading
========== =============================================== ====================
t          time, uniform sampling                          s
command    velocity command (setpoint of the velocity      m/min (rotary rpm)
           loop), acting from this sample to the next
velocity   actual axis velocity, mean over the sample      m/min (rotary rpm)
           (encoder position difference)
current    motor current (torque-producing)                A
position   actual axis position                            mm (rotary deg)
setpoint   position setpoint of the position loop          mm (rotary deg)
========== =============================================== ====================

Errors are ``ValueError`` naming the trace, the column and the row (0 = first
data row; for a CSV also its line number).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import polars as pl

__all__ = ["COLUMNS", "Trace", "parse_header", "read_trace"]

#: Canonical column -> (linear unit, rotary unit) the package works in.
COLUMNS: dict[str, tuple[str, str]] = {
    "t": ("s", "s"),
    "command": ("m/min", "rpm"),
    "velocity": ("m/min", "rpm"),
    "current": ("A", "A"),
    "position": ("mm", "deg"),
    "setpoint": ("mm", "deg"),
}

# Factor from a unit to the working unit of its quantity.
_TIME = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}
_LINEAR_VELOCITY = {"m/min": 1.0, "mm/min": 1e-3, "mm/s": 0.06, "m/s": 60.0}
_ROTARY_VELOCITY = {"rpm": 1.0, "rev/min": 1.0, "1/min": 1.0, "deg/s": 60.0 / 360.0, "rad/s": 60.0 / (2 * math.pi)}
_CURRENT = {"a": 1.0, "ma": 1e-3}
_LINEAR_POSITION = {"mm": 1.0, "m": 1000.0, "um": 1e-3, "µm": 1e-3}
_ROTARY_POSITION = {"deg": 1.0, "mdeg": 1e-3, "rad": 180.0 / math.pi}

_HEADER = re.compile(r"^\s*([^\[\]()]+?)\s*(?:[\[(]\s*([^\[\]()]*?)\s*[\])])?\s*$")


def parse_header(header: str) -> tuple[str, str | None]:
    """Split a column header into its name and unit.

    Parameters
    ----------
    header : str
        ``"velocity[m/min]"``, ``"t (ms)"`` or a bare name.

    Returns
    -------
    name : str
        The name, lower case, surrounding spaces removed.
    unit : str or None
        The unit in brackets or parentheses, or None.
    """
    m = _HEADER.match(header)
    if m is None:
        return header.strip().lower(), None
    return m.group(1).lower(), (m.group(2) or None)


def _factor(column: str, unit: str, rotary: bool, where: str) -> float:
    table = {
        "t": _TIME,
        "command": _ROTARY_VELOCITY if rotary else _LINEAR_VELOCITY,
        "velocity": _ROTARY_VELOCITY if rotary else _LINEAR_VELOCITY,
        "current": _CURRENT,
        "position": _ROTARY_POSITION if rotary else _LINEAR_POSITION,
        "setpoint": _ROTARY_POSITION if rotary else _LINEAR_POSITION,
    }[column]
    key = unit.strip().lower() if column == "current" else unit.strip()
    if key not in table:
        kind = "rotary" if rotary else "linear"
        raise ValueError(f"{where}: column `{column}` has unit {unit!r}, not one of {sorted(table)} ({kind} axis)")
    return table[key]


class Trace(NamedTuple):
    """One measured record of one axis, in the package's units.

    Attributes
    ----------
    name : str
        Where it came from (file name or the caller's label).
    te : float
        Sampling period, s.
    t : numpy.ndarray
        Time, s.
    columns : dict of str to numpy.ndarray
        The other canonical columns present: command/velocity in m/min (rotary
        rpm), current in A, position/setpoint in mm (rotary deg).
    """

    name: str
    te: float
    t: np.ndarray
    columns: dict[str, np.ndarray]

    def has(self, column: str) -> bool:
        """Whether ``column`` is present."""
        return column in self.columns

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)


def _frame(source, name: str | None) -> tuple[pl.DataFrame, str, bool]:
    if isinstance(source, pl.DataFrame):
        return source, name or "trace", False
    p = Path(os.fspath(source))
    if not p.is_file():
        raise FileNotFoundError(f"trace file not found: {p}")
    suffix = p.suffix.lower()
    if suffix == ".parquet":
        return pl.read_parquet(p), name or p.name, False
    if suffix in (".csv", ".txt"):
        try:
            df = pl.read_csv(p, infer_schema_length=None, comment_prefix="#")
        except pl.exceptions.PolarsError as e:
            raise ValueError(f"{p.name}: not a readable CSV table ({e})") from None
        return df, name or p.name, True
    raise ValueError(f"{p.name}: unsupported trace format {p.suffix!r} (use .csv or .parquet)")


def _row(k: int, csv: bool) -> str:
    return f"row {k} (line {k + 2})" if csv else f"row {k}"


def read_trace(
    source: str | os.PathLike[str] | pl.DataFrame,
    required: Sequence[str],
    optional: Sequence[str] = (),
    *,
    rotary: bool = False,
    columns: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
    name: str | None = None,
    min_samples: int = 10,
) -> Trace:
    """Read and check one trace.

    Parameters
    ----------
    source : path or polars.DataFrame
        A ``.csv`` or ``.parquet`` file, or a table.
    required : sequence of str
        Canonical columns that must be present (see :data:`COLUMNS`).
    optional : sequence of str
        Canonical columns read when present.
    rotary : bool
        The axis is rotary (velocities rpm, positions deg).
    columns : mapping of str to str, optional
        Canonical column -> header name in the file, for files that name them
        differently (``{"velocity": "nact"}``).
    units : mapping of str to str, optional
        Canonical column -> unit, for headers without one (a unit in the
        header wins; a contradicting one is an error).
    name : str, optional
        Label in error messages (default: the file name).
    min_samples : int
        Fewest samples accepted.

    Returns
    -------
    Trace
        The columns in the package's units (t s, velocities m/min or rpm,
        current A, positions mm or deg).

    Raises
    ------
    ValueError
        A missing column (named), an unknown unit, a value that is not a
        finite number (column and row named), time not increasing or not
        uniformly sampled (row named), fewer than ``min_samples`` samples.
    """
    df, label, csv = _frame(source, name)
    columns = dict(columns or {})
    units = dict(units or {})
    for key in list(columns) + list(units):
        if key not in COLUMNS:
            raise ValueError(f"{label}: unknown canonical column {key!r} (expected one of {', '.join(COLUMNS)})")
    headers: dict[str, tuple[str, str | None]] = {}
    for h in df.columns:
        nm, unit = parse_header(h)
        headers.setdefault(nm, (h, unit))
    raw_headers = {h: parse_header(h)[1] for h in df.columns}
    found: dict[str, tuple[str, str | None]] = {}
    for col in list(required) + list(optional):
        if col in columns:
            h = columns[col]
            if h not in raw_headers:
                nm, _ = parse_header(h)
                if nm not in headers:
                    raise ValueError(f"{label}: lacks column `{h}` (given for `{col}`; has {', '.join(df.columns)})")
                h = headers[nm][0]
            found[col] = (h, raw_headers[h])
        elif col in headers:
            found[col] = headers[col]
        elif col in required:
            raise ValueError(f"{label}: lacks column `{col}` (has {', '.join(df.columns) or 'no columns'})")
    out: dict[str, np.ndarray] = {}
    for col, (h, unit) in found.items():
        given = units.get(col)
        if unit is not None and given is not None and unit.strip() != given.strip():
            raise ValueError(f"{label}: column `{h}` says unit {unit!r} but {given!r} was given for `{col}`")
        unit = unit or given or COLUMNS[col][1 if rotary else 0]
        factor = _factor(col, unit, rotary, label)
        try:
            arr = df[h].cast(pl.Float64, strict=True).to_numpy()
        except pl.exceptions.PolarsError:
            values = df[h].to_list()
            k = next(i for i, v in enumerate(values) if not _is_number(v))
            raise ValueError(f"{label}: column `{h}` at {_row(k, csv)}: not a number ({values[k]!r})") from None
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{label}: column `{h}` at {_row(k, csv)}: not a finite number ({arr[k]})")
        out[col] = np.ascontiguousarray(arr * factor)
    t = out.pop("t")
    if t.size < max(2, min_samples):
        raise ValueError(f"{label}: {t.size} samples, too short (needs at least {max(2, min_samples)})")
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0.0)
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(
            f"{label}: column `{found['t'][0]}` at {_row(k, csv)}: time is not increasing ({t[k - 1]} s -> {t[k]} s)"
        )
    te = float((t[-1] - t[0]) / (t.size - 1))
    off = np.flatnonzero(np.abs(dt - te) > 1e-3 * te)
    if off.size:
        k = int(off[0]) + 1
        raise ValueError(
            f"{label}: column `{found['t'][0]}` at {_row(k, csv)}: non-uniform sampling "
            f"(step {dt[k - 1]:.6g} s, mean {te:.6g} s); resample the trace to a fixed period"
        )
    return Trace(label, te, t, out)


def _is_number(v) -> bool:
    if v is None:
        return False
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True
