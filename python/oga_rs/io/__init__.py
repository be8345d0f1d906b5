"""Toolpath I/O: APT/CL, ISO G-code, CSV and Parquet ↔ one Polars table.

The toolpath table (the interface the planner and the other modules rely on)
has one row per block (thesis Ch.1 §2.4, G1 tool path), in this order:

==============  =======  ======================================================
column          dtype    meaning
==============  =======  ======================================================
``block``       Int64    0, 1, 2, ... (renumbered after reading)
``line``        Int64    1-based source line of the motion record (Parquet: row);
                         rows sampled from one arc or cycle share its line
``x, y, z``     Float64  tool tip C_L, mm, workpiece frame (joint-form G-code
                         with A/B/C off zero: by the machine's FKT, see :mod:`.gcode`)
``i, j, k``     Float64  unit tool axis u, tip → spindle
``feed``        Float64  programmed feed of the move *to* this row, m/min; null
                         where none is programmed (before the first feed word)
                         and on rapid rows
``motion``      Utf8     ``"feed"`` or ``"rapid"`` (APT RAPID/RAPTO, G0, the
                         approach and retract moves of drilling cycles)
``operation``   Utf8     CAM operation name (APT ``TOOL PATH/name``), or null
==============  =======  ======================================================

CSV/Parquet keep their extra columns after these. Arcs (APT ``CIRCLE/``,
G2/G3, helices) and drilling cycles (APT ``CYCLE/``) are expanded into
ordinary rows: arcs sampled within ``chord_tolerance`` (default
:data:`CHORD_TOLERANCE` = 1e-3 mm: no point of the true arc is farther from
the polyline through the rows). G93 inverse-time blocks get the equivalent
feed (block length × F); rotary-only G93 blocks get a null feed and a warning.

The rule: every motion record is interpreted exactly or the file is refused
with :class:`ToolpathError` (a ``ValueError``) naming the file, the line, the
construct and what to do — malformed numbers, missing fields, |u| more than
1e-3 away from 1 (smaller deviations are normalised), unknown or mixed
units, reversal spikes (consecutive feed segments turning by more than
170°), dialects and constructs not interpreted (Heidenhain conversational,
Sinumerik frames and variables, NURBS, ...). Records that move nothing and
need attention give a :class:`ToolpathWarning` (unknown APT words, duplicate
consecutive blocks dropped, axes taken from a later block, an inch part too
large for inches); :func:`read_toolpath_with_warnings` collects them. With a
``travel`` (or a machine), a part whose extent cannot fit the machine's
travel is refused with the numbers. The dialect each format accepts is
documented in :mod:`oga_rs.io.apt`, :mod:`oga_rs.io.gcode` and
:mod:`oga_rs.io.tabular`.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import polars as pl

from ._common import (
    CHORD_TOLERANCE,
    REVERSAL_ANGLE_DEG,
    TOOLPATH_COLUMNS,
    UNIT_TOLERANCE,
    ToolpathError,
    ToolpathWarning,
    resolve_format,
)
from .apt import read_apt, write_apt
from .gcode import read_gcode, read_gcode_joints, write_gcode
from .tabular import read_csv, read_parquet, write_csv, write_parquet

__all__ = [
    "CHORD_TOLERANCE",
    "REVERSAL_ANGLE_DEG",
    "TOOLPATH_COLUMNS",
    "UNIT_TOLERANCE",
    "ToolpathError",
    "ToolpathWarning",
    "read_gcode_joints",
    "read_toolpath",
    "read_toolpath_with_warnings",
    "write_toolpath",
]

_READERS = {"apt": read_apt, "gcode": read_gcode, "csv": read_csv, "parquet": read_parquet}


def read_toolpath(
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    reversal_angle: float | None = REVERSAL_ANGLE_DEG,
    chord_tolerance: float = CHORD_TOLERANCE,
    start: Sequence[float] | None = None,
    travel=None,
    tilt_axis: str | None = None,
) -> pl.DataFrame:
    """Read a toolpath file into the toolpath table (see the module docstring).

    Parameters
    ----------
    path : path-like
        The file.
    format : str, optional
        ``"apt"`` (aliases ``"cl"``, ``"cls"``, ``"clsf"``, ``"ncl"``),
        ``"gcode"`` (``"nc"``, ``"ngc"``, ``"mpf"``, ...), ``"csv"`` or
        ``"parquet"``. Default: from the extension (.cl .cls .clsf .apt
        .aptsource .ncl; .nc .ngc .gcode .mpf .spf .iso .tap .h; .csv;
        .parquet .pq), else from the content.
    reversal_angle : float or None
        Direction change (deg) that counts as a reversal spike; None turns the
        check off.
    chord_tolerance : float
        Chordal tolerance (mm) for sampling arcs into rows.
    start : (x, y, z), optional
        G-code only: the position before the first block (mm), for programs
        whose first moves leave axes out.
    travel : ((xlo, xhi), (ylo, yhi), (zlo, zhi)) or Machine, optional
        Machine travel (mm): a part that cannot fit it is refused. A Machine
        also gives the G-code reader its tilt axis (A or B).
    tilt_axis : {"A", "B"}, optional
        G-code only: the rotary word of joint blocks besides C (default: the
        one of the Machine given as ``travel``, else "A"); the other one is
        refused naming the line.

    Returns
    -------
    polars.DataFrame
        The toolpath table. Joint-form G-code whose rotary axes leave zero is
        read through the machine's FKT (``travel`` must then be the Machine;
        without one it is refused naming the line) and keeps the programmed
        rotary joints as columns (``A, C`` or ``B, C``), which :func:`oga_rs.plan`
        follows (see :mod:`oga_rs.io.gcode`).
    """
    fmt = resolve_format(path, format)
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such toolpath file")
    kw = {"reversal_angle": reversal_angle, "travel": travel}
    if fmt in ("apt", "gcode"):
        kw["chord_tolerance"] = chord_tolerance
    if fmt == "gcode":
        kw["start"] = start
        kw["tilt_axis"] = tilt_axis
    elif start is not None:
        raise ValueError("start applies to G-code only")
    elif tilt_axis is not None:
        raise ValueError("tilt_axis applies to G-code only")
    return _READERS[fmt](p, **kw)


def read_toolpath_with_warnings(
    path: str | os.PathLike[str], format: str | None = None, **kwargs
) -> tuple[pl.DataFrame, list[str]]:
    """:func:`read_toolpath` returning ``(table, warnings)``: the
    :class:`ToolpathWarning` messages as strings, in order, not printed.

    Parameters
    ----------
    path : path-like
        The toolpath file.
    format : str, optional
        The dialect, as in :func:`read_toolpath` (default: from the extension
        or the content).
    **kwargs
        The keyword options of :func:`read_toolpath` (``reversal_angle`` deg,
        ``chord_tolerance`` mm, ``start`` mm, ``travel``).

    Returns
    -------
    tuple of (polars.DataFrame, list of str)
        The toolpath table of :func:`read_toolpath` and the reader warnings
        (records that move nothing, notes on the dialect), in file order.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ToolpathWarning)
        df = read_toolpath(path, format, **kwargs)
    notes = []
    for w in caught:
        if issubclass(w.category, ToolpathWarning):
            notes.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return df, notes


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

    Parameters
    ----------
    df : polars.DataFrame
        The toolpath table (``x, y, z`` mm, ``i, j, k``, optional ``feed`` m/min).
    path : path
        The output file.
    format : {"apt", "cl", "gcode", "csv", "parquet"}, optional
        The dialect (default: from the extension).
    overwrite : bool
        Replace an existing file.
    decimals : int
        Decimals of the positions (mm) in APT and G-code.
    comments : sequence of str, optional
        Comment lines at the top.
    partno : str, optional
        APT ``PARTNO``.
    cutter : sequence of float, optional
        APT ``CUTTER/d,r,e,f,a,b,h`` values (mm, deg).

    Returns
    -------
    pathlib.Path
        The file written.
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
