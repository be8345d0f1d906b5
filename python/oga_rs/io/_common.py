"""Shared pieces of the toolpath readers and writers.

A toolpath is a Polars DataFrame, one row per block (one G1 tool positioning,
thesis Ch.1 §2.4): ``block`` (0..), ``line`` (1-based source line, or 1-based
row for Parquet), ``x, y, z`` (tool tip C_L, mm, workpiece frame), ``i, j, k``
(unit tool axis u, pointing from the tip towards the spindle) and ``feed``
(m/min, null where no feed is programmed: before the first FEDRAT/F word and
on rapid moves). Formats may add columns (CC data of CSV/Parquet files).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import polars as pl

#: Columns every toolpath DataFrame carries, in this order.
TOOLPATH_COLUMNS: tuple[str, ...] = ("block", "line", "x", "y", "z", "i", "j", "k", "feed")

#: Accepted deviation of |u| from 1 before a reader refuses the block; smaller
#: deviations (rounding in the source file) are normalised away.
UNIT_TOLERANCE = 1e-3

#: Direction change between consecutive C_L segments above which a block is
#: taken for a reversal spike ("goes back on itself").
REVERSAL_ANGLE_DEG = 170.0

#: Two consecutive blocks closer than this (mm, and in |Δu|) are duplicates.
DUPLICATE_TOLERANCE = 1e-9

MM_PER_INCH = 25.4

EXTENSIONS: dict[str, str] = {
    ".cl": "apt",
    ".cls": "apt",
    ".apt": "apt",
    ".aptsource": "apt",
    ".nc": "gcode",
    ".ngc": "gcode",
    ".gcode": "gcode",
    ".mpf": "gcode",
    ".spf": "gcode",
    ".iso": "gcode",
    ".tap": "gcode",
    ".csv": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
}

FORMAT_ALIASES: dict[str, str] = {
    "apt": "apt",
    "cl": "apt",
    "cldata": "apt",
    "gcode": "gcode",
    "g-code": "gcode",
    "iso": "gcode",
    "nc": "gcode",
    "csv": "csv",
    "parquet": "parquet",
}


class ToolpathError(ValueError):
    """A toolpath file that cannot be read as a valid tool path.

    ``path`` and ``line`` (1-based source line, or row for Parquet; None when
    the problem is not tied to one line) locate the problem; ``str(err)``
    reads ``path:line: message``.
    """

    def __init__(self, message: str, path: str | os.PathLike[str] | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        where = self.path or "<toolpath>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")


def resolve_format(path: str | os.PathLike[str], format: str | None) -> str:
    """Normalised format name from an explicit ``format`` or the extension."""
    if format is not None:
        key = format.lower().lstrip(".")
        if key in FORMAT_ALIASES:
            return FORMAT_ALIASES[key]
        if "." + key in EXTENSIONS:
            return EXTENSIONS["." + key]
        raise ValueError(f"unknown toolpath format {format!r}; use one of apt, gcode, csv, parquet")
    ext = Path(path).suffix.lower()
    if ext in EXTENSIONS:
        return EXTENSIONS[ext]
    raise ValueError(
        f"{path}: cannot tell the toolpath format from the extension {ext!r}; "
        "pass format='apt' | 'gcode' | 'csv' | 'parquet'"
    )


def finish(
    path: str | os.PathLike[str],
    lines: Sequence[int] | np.ndarray,
    xyz: np.ndarray,
    ijk: np.ndarray,
    feed: np.ndarray,
    rapid: np.ndarray | None = None,
    extra: pl.DataFrame | None = None,
    *,
    reversal_angle: float | None = REVERSAL_ANGLE_DEG,
) -> pl.DataFrame:
    """Validate parsed blocks and build the toolpath DataFrame.

    ``feed`` is in m/min with NaN for "not programmed". Checks, in order:
    finite values, |u| within :data:`UNIT_TOLERANCE` of 1 (then normalised),
    duplicate consecutive blocks (dropped, one warning with the count),
    reversal spikes between consecutive feed segments (error).
    """
    lines = np.asarray(lines, dtype=np.int64)
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    ijk = np.asarray(ijk, dtype=np.float64).reshape(-1, 3)
    feed = np.asarray(feed, dtype=np.float64).reshape(-1)
    n = len(lines)
    rapid = np.zeros(n, dtype=bool) if rapid is None else np.asarray(rapid, dtype=bool)

    def at(idx: int) -> int:
        return int(lines[idx])

    bad = ~np.isfinite(xyz).all(axis=1) | ~np.isfinite(ijk).all(axis=1)
    if bad.any():
        raise ToolpathError("non-finite coordinate", path, at(int(np.argmax(bad))))
    badf = np.isinf(feed) | (feed <= 0)
    if badf.any():
        raise ToolpathError("feed must be positive and finite", path, at(int(np.argmax(badf))))

    norm = np.linalg.norm(ijk, axis=1)
    off = np.abs(norm - 1.0) > UNIT_TOLERANCE
    if off.any():
        b = int(np.argmax(off))
        raise ToolpathError(
            f"tool axis is not a unit vector: |u| = {norm[b]:.6g} (tolerance {UNIT_TOLERANCE:g})", path, at(b)
        )
    if n:
        ijk = ijk / norm[:, None]

    if n > 1:
        same = np.zeros(n, dtype=bool)
        dp = np.abs(np.diff(xyz, axis=0)).max(axis=1)
        du = np.abs(np.diff(ijk, axis=0)).max(axis=1)
        same[1:] = (dp <= DUPLICATE_TOLERANCE) & (du <= DUPLICATE_TOLERANCE)
        ndup = int(same.sum())
        if ndup:
            warnings.warn(
                f"{path}: dropped {ndup} duplicate consecutive block{'s' if ndup != 1 else ''}",
                stacklevel=3,
            )
            keep = ~same
            lines, xyz, ijk, feed, rapid = lines[keep], xyz[keep], ijk[keep], feed[keep], rapid[keep]
            if extra is not None:
                extra = extra.filter(pl.Series(keep))
            n = len(lines)

    if reversal_angle is not None and n > 2:
        _check_reversals(path, lines, xyz, rapid, reversal_angle)

    data: dict[str, object] = {
        "block": pl.Series("block", np.arange(n, dtype=np.int64)),
        "line": pl.Series("line", lines),
        "x": xyz[:, 0],
        "y": xyz[:, 1],
        "z": xyz[:, 2],
        "i": ijk[:, 0],
        "j": ijk[:, 1],
        "k": ijk[:, 2],
        "feed": pl.Series("feed", feed, dtype=pl.Float64, nan_to_null=True),
    }
    df = pl.DataFrame(data)
    if extra is not None and extra.width:
        df = df.with_columns(extra.drop([c for c in extra.columns if c in TOOLPATH_COLUMNS]).get_columns())
    return df


def _check_reversals(path, lines, xyz, rapid, angle_deg) -> None:
    """A block whose incoming and outgoing C_L segments turn by more than
    ``angle_deg`` is a reversal spike. Zero-length segments (pure
    reorientations) are skipped; rapid moves (retracts, plunges) are exempt."""
    seg = np.diff(xyz, axis=0)
    length = np.linalg.norm(seg, axis=1)
    moving = length > DUPLICATE_TOLERANCE
    cos_lim = np.cos(np.radians(angle_deg))
    prev = -1  # index of the last moving feed segment
    for s in range(len(seg)):
        if not moving[s]:
            continue
        if rapid[s + 1]:  # segment s ends at block s+1, which carries its motion mode
            prev = -1
            continue
        if prev >= 0:
            c = float(seg[prev] @ seg[s]) / (length[prev] * length[s])
            if c < cos_lim:
                turn = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
                raise ToolpathError(
                    f"reversal spike: the path turns by {turn:.1f} deg at this block (limit {angle_deg:g} deg)",
                    path,
                    int(lines[s]),
                )
        prev = s
