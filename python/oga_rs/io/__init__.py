"""Toolpath I/O: APT/CL, ISO G-code, CSV and Parquet ↔ one Polars table.

The table has one row per block (thesis Ch.1 §2.4, G1 tool path): ``block``
(0..), ``line`` (1-based source line; Parquet: row), ``x, y, z`` (tool tip
C_L, mm, workpiece frame), ``i, j, k`` (unit tool axis u, tip → spindle) and
``feed`` (m/min, null where no feed is programmed: before the first feed
word and on rapid moves). CSV/Parquet keep their extra columns.

Every reader validates what it reads and raises :class:`ToolpathError` (a
``ValueError``) naming the file and line: malformed numbers, missing fields,
|u| more than 1e-3 away from 1 (smaller deviations are normalised), unknown
or mixed units, reversal spikes (consecutive feed segments turning by more
than 170°). Duplicate consecutive blocks are dropped with one warning giving
the count. The dialect each format accepts is documented in
:mod:`oga_rs.io.apt`, :mod:`oga_rs.io.gcode` and :mod:`oga_rs.io.tabular`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import polars as pl

from ._common import (
    REVERSAL_ANGLE_DEG,
    TOOLPATH_COLUMNS,
    UNIT_TOLERANCE,
    ToolpathError,
    resolve_format,
)
from .apt import read_apt, write_apt
from .gcode import read_gcode, read_gcode_joints, write_gcode
from .tabular import read_csv, read_parquet, write_csv, write_parquet

__all__ = [
    "REVERSAL_ANGLE_DEG",
    "TOOLPATH_COLUMNS",
    "UNIT_TOLERANCE",
    "ToolpathError",
    "read_gcode_joints",
    "read_toolpath",
    "write_toolpath",
]

_READERS = {"apt": read_apt, "gcode": read_gcode, "csv": read_csv, "parquet": read_parquet}


def read_toolpath(
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    reversal_angle: float | None = REVERSAL_ANGLE_DEG,
) -> pl.DataFrame:
    """Read a toolpath file into the toolpath table.

    ``format`` is ``"apt"`` (alias ``"cl"``), ``"gcode"``, ``"csv"`` or
    ``"parquet"``; by default it comes from the extension (.cl/.cls/.apt,
    .nc/.ngc/.gcode/.mpf/.iso/.tap, .csv, .parquet/.pq). ``reversal_angle``
    (deg) is the direction change that counts as a reversal spike; None turns
    the check off. For joint-space G-code (A/C words) x, y, z are the
    programmed machine X, Y, Z, not C_L (see :mod:`oga_rs.io.gcode`).
    """
    fmt = resolve_format(path, format)
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such toolpath file")
    return _READERS[fmt](p, reversal_angle=reversal_angle)


def write_toolpath(
    df: pl.DataFrame,
    path: str | os.PathLike[str],
    format: str | None = None,
    overwrite: bool = False,
    *,
    decimals: int = 6,
    comments: Sequence[str] | None = None,
    partno: str | None = None,
    cutter: Sequence[float] | None = None,
) -> Path:
    """Write a toolpath table as APT/CL, G-code (Siemens tool-vector form), CSV or Parquet.

    Needs columns ``x, y, z, i, j, k``; ``feed`` (m/min, null = rapid) is
    optional. APT and G-code print positions with ``decimals`` decimals (mm)
    and the tool axis with ``decimals + 3``; ``comments`` go to ``$$`` / ``;``
    lines at the top; ``partno`` and ``cutter`` (APT ``CUTTER/d,r,e,f,a,b,h``)
    only apply to APT. CSV and Parquet keep every column but ``line``, at full
    precision. An existing file is never replaced unless ``overwrite=True``
    (FileExistsError). The file appears complete or not at all.
    """
    fmt = resolve_format(path, format)
    p = Path(path)
    missing = [c for c in "xyzijk" if c not in df.columns]
    if missing:
        raise ValueError(f"toolpath table lacks column(s) {', '.join(missing)}")
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        if fmt == "apt":
            write_apt(
                df,
                tmp,
                decimals=decimals,
                comments=list(comments or []),
                partno=partno,
                cutter=tuple(cutter) if cutter else None,
            )
        elif fmt == "gcode":
            write_gcode(df, tmp, decimals=decimals, comments=list(comments or []))
        elif fmt == "csv":
            write_csv(df, tmp)
        else:
            write_parquet(df, tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600
        if not overwrite and p.exists():
            raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p
