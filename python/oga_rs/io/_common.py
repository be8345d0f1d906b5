"""Shared pieces of the toolpath readers and writers.

A toolpath is a Polars DataFrame, one row per block (one G1 tool positioning,
thesis Ch.1 §2.4): ``block`` (0..), ``line`` (1-based source line, or 1-based
row for Parquet), ``x, y, z`` (tool tip C_L, mm, workpiece frame), ``i, j, k``
(unit tool axis u, pointing from the tip towards the spindle), ``feed``
(m/min, null where no feed is programmed: before the first FEDRAT/F word and
on rapid moves), ``motion`` ("feed" | "rapid") and ``operation`` (name of the
CAM operation, or null). Formats may add columns (CC data of CSV/Parquet files).
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import polars as pl

from .. import _core

#: Columns every toolpath DataFrame carries, in this order.
TOOLPATH_COLUMNS: tuple[str, ...] = ("block", "line", "x", "y", "z", "i", "j", "k", "feed", "motion", "operation")

#: Default chordal tolerance (mm) within which arcs (APT CIRCLE, G2/G3) are
#: sampled into ordinary rows: no point of the true arc is farther than this
#: from the polyline through the rows.
CHORD_TOLERANCE = 1e-3

#: An arc's end point may lie this far (mm, plus 1e-5 of the radius) off the
#: circle through its start point (rounding of the printed values); farther,
#: the arc is refused.
RADIUS_TOLERANCE = 5e-3

#: Accepted deviation of |u| from 1 before a reader refuses the block; smaller
#: deviations (rounding in the source file) are normalised away.
UNIT_TOLERANCE = 1e-3

#: Direction change between consecutive C_L segments above which a block is
#: taken for a reversal spike ("goes back on itself").
REVERSAL_ANGLE_DEG = 170.0

#: Two consecutive blocks closer than this (mm, and in |Δu|) are duplicates.
DUPLICATE_TOLERANCE = 1e-9

#: Largest magnitude a number of a part program may have, in any unit (1e9 mm
#: is 1000 km): larger values are refused where they are read, so that the
#: geometry downstream (arcs, frames, sums of squares) cannot overflow into
#: inf or NaN. Found by benchmarks/fuzz_readers.py (a GOTO of 1.4e238 in a
#: CIRCLE raised OverflowError).
MAX_ABS_NUMBER = 1e9

MM_PER_INCH = 25.4

EXTENSIONS: dict[str, str] = {
    ".cl": "apt",
    ".cls": "apt",
    ".apt": "apt",
    ".aptsource": "apt",
    ".clsf": "apt",
    ".ncl": "apt",
    ".nc": "gcode",
    ".ngc": "gcode",
    ".gcode": "gcode",
    ".mpf": "gcode",
    ".spf": "gcode",
    ".iso": "gcode",
    ".tap": "gcode",
    ".h": "gcode",  # Heidenhain: the G-code reader refuses it by name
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


class ToolpathWarning(UserWarning):
    """A record that moves nothing was ignored or needs the user's attention.

    Never used for motion: motion is interpreted exactly or refused with a
    :class:`ToolpathError`. :func:`oga_rs.io.read_toolpath_with_warnings`
    collects them as a list of strings.
    """


def warn(path, message: str) -> None:
    """Issue one :class:`ToolpathWarning` ``path: message``."""
    warnings.warn(f"{path}: {message}", ToolpathWarning, stacklevel=3)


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
    sniffed = sniff_format(path)
    if sniffed is not None:
        return sniffed
    raise ValueError(
        f"{path}: cannot tell the toolpath format from the extension {ext!r} or the content; "
        "pass format='apt' | 'gcode' | 'csv' | 'parquet'"
    )


_APT_SNIFF = re.compile(
    r"^\s*(GOTO|FEDRAT|TOOL PATH|MULTAX|PARTNO|LOADTL|UNITS?|TLAXIS|CUTTER|RAPID|SPINDL)\s*(/|$)", re.I | re.M
)
_GCODE_SNIFF = re.compile(r"^\s*(N\d+\s*)?(G0*[0-3]\b|G9[0-5]\b|G1[7-9]\b|G2[01]\b)", re.I | re.M)
_HEIDENHAIN_SNIFF = re.compile(r"^\s*\d+\s+BEGIN\s+PGM\b", re.I | re.M)


def sniff_format(path: str | os.PathLike[str]) -> str | None:
    """Format from the first 64 KiB of the content: APT statements, G-code
    words (Heidenhain conversational goes to the G-code reader, which refuses
    it by name), a CSV header with x..k, a Parquet magic number; None when
    nothing fits or the file cannot be read."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return None
    if head.startswith(b"PAR1"):
        return "parquet"
    text = head.decode("utf-8-sig", errors="replace")
    first = text.lstrip().splitlines()[0] if text.strip() else ""
    if {"x", "y", "z", "i", "j", "k"} <= {c.strip().strip('"').lower() for c in first.split(",")}:
        return "csv"
    if _HEIDENHAIN_SNIFF.search(text):
        return "gcode"
    apt, gcode = len(_APT_SNIFF.findall(text)), len(_GCODE_SNIFF.findall(text))
    if apt or gcode:
        return "apt" if apt >= gcode else "gcode"
    return None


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
    operation: Sequence[str | None] | np.ndarray | pl.Series | None = None,
    exempt: np.ndarray | None = None,
) -> pl.DataFrame:
    """Validate parsed blocks and build the toolpath DataFrame.

    ``feed`` is in m/min with NaN for "not programmed". Checks, in order:
    finite values, |u| within :data:`UNIT_TOLERANCE` of 1 (then normalised),
    duplicate consecutive blocks (dropped, one warning with the count),
    reversal spikes between consecutive feed segments (error; blocks flagged
    in ``exempt`` — feed retracts of tapping/boring cycles — may reverse).
    ``operation`` gives each block's operation name (None = none).
    """
    lines = np.asarray(lines, dtype=np.int64)
    xyz = np.ascontiguousarray(xyz, dtype=np.float64).reshape(-1, 3)
    ijk = np.ascontiguousarray(ijk, dtype=np.float64).reshape(-1, 3)
    feed = np.asarray(feed, dtype=np.float64).reshape(-1)
    n = len(lines)
    rapid = np.zeros(n, dtype=bool) if rapid is None else np.asarray(rapid, dtype=bool)
    exempt = np.zeros(n, dtype=bool) if exempt is None else np.asarray(exempt, dtype=bool)
    if operation is None:
        ops = pl.Series("operation", [None] * n, dtype=pl.Utf8)
    elif isinstance(operation, pl.Series):
        ops = operation.cast(pl.Utf8).alias("operation")
    else:
        ops = pl.Series("operation", list(operation), dtype=pl.Utf8)

    def at(idx: int) -> int:
        return int(lines[idx])

    free = rapid | exempt
    reversal_cos = None if reversal_angle is None else float(np.cos(np.radians(reversal_angle)))
    # one pass in the core (toolpath_checks.rs): finite, unit axes, duplicates, reversals
    (non_finite, non_unit, reversal), axes, same = _core.toolpath_checks(
        xyz, ijk, free, UNIT_TOLERANCE, DUPLICATE_TOLERANCE, reversal_cos
    )
    if non_finite is not None:
        raise ToolpathError("non-finite coordinate", path, at(non_finite))
    badf = np.isinf(feed) | (feed <= 0)
    if badf.any():
        raise ToolpathError("feed must be positive and finite", path, at(int(np.argmax(badf))))
    if non_unit is not None:
        b, norm_b = non_unit
        raise ToolpathError(
            f"tool axis is not a unit vector: |u| = {norm_b:.6g} (tolerance {UNIT_TOLERANCE:g})", path, at(b)
        )
    ijk = axes
    ndup = int(np.count_nonzero(same))
    if ndup:
        warnings.warn(
            f"{path}: dropped {ndup} duplicate consecutive block{'s' if ndup != 1 else ''} (no motion)",
            ToolpathWarning,
            stacklevel=3,
        )
    if reversal is not None:
        b, cos_turn = reversal
        turn = np.degrees(np.arccos(np.clip(cos_turn, -1.0, 1.0)))
        raise ToolpathError(
            f"reversal spike: the path turns by {turn:.1f} deg at this block (limit {reversal_angle:g} deg)",
            path,
            at(b),
        )
    if ndup:
        keep = ~same
        lines, xyz, ijk, feed, rapid = lines[keep], xyz[keep], ijk[keep], feed[keep], rapid[keep]
        exempt, ops = exempt[keep], ops.filter(pl.Series(keep))
        if extra is not None:
            extra = extra.filter(pl.Series(keep))
        n = len(lines)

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
        # built by polars: a NumPy string array takes ~100x longer to convert
        "motion": pl.select(
            pl.when(pl.Series(rapid, dtype=pl.Boolean)).then(pl.lit("rapid")).otherwise(pl.lit("feed")).alias("motion")
        ).to_series(),
        "operation": ops,
    }
    df = pl.DataFrame(data)
    if extra is not None and extra.width:
        df = df.with_columns(extra.drop([c for c in extra.columns if c in TOOLPATH_COLUMNS]).get_columns())
    return df


#: Without a machine, a part declared in inches whose bounding box diagonal
#: exceeds this (mm) gets a warning with the numbers: few machine tools
#: travel more, and an inch declaration on a mm file multiplies it by 25.4.
PLAUSIBLE_INCH_DIAGONAL_MM = 3000.0


def travel_of(travel) -> np.ndarray | None:
    """Travel as a (3, 2) array (mm) from ``((xlo, xhi), (ylo, yhi), (zlo,
    zhi))`` or from a :class:`~oga_rs.machine.Machine` whose kinematics carry
    ``x_range``, ``y_range``, ``z_range``; None when not given."""
    if travel is None:
        return None
    if hasattr(travel, "data"):
        kin = travel.data.get("kinematics", {})
        ranges = [kin.get(f"{a}_range") for a in "xyz"]
        if any(r is None for r in ranges):
            return None
        travel = ranges
    t = np.asarray(travel, dtype=np.float64)
    if t.shape != (3, 2) or not np.isfinite(t).all() or (t[:, 1] < t[:, 0]).any():
        raise ValueError(f"travel must be ((xlo, xhi), (ylo, yhi), (zlo, zhi)) in mm, got {travel!r}")
    return t


def check_extent(path, xyz: np.ndarray, lines, declared_inch: bool, travel) -> None:
    """Refuse a part that cannot fit the machine's travel box in any
    orientation (bounding box diagonal of the tool tips larger than the travel
    box diagonal), naming the declared units when they are inches; without a
    travel, warn about an inch part larger than
    :data:`PLAUSIBLE_INCH_DIAGONAL_MM`."""
    if len(xyz) == 0:
        return
    # per column: NumPy's min(axis=0) of an (N, 3) array is several times slower
    lo = np.array([xyz[:, c].min() for c in range(3)])
    hi = np.array([xyz[:, c].max() for c in range(3)])
    span = hi - lo
    diag = float(np.linalg.norm(span))
    dims = " x ".join(f"{v:.1f}" for v in span)
    inch_note = ""
    if declared_inch:
        inch_note = (
            f"; the file declares inches: read as mm it would span {' x '.join(f'{v / MM_PER_INCH:.1f}' for v in span)} mm"
            " — check the UNITS / G20 declaration"
        )
    t = travel_of(travel)
    if t is not None:
        tspan = t[:, 1] - t[:, 0]
        tdiag = float(np.linalg.norm(tspan))
        if diag > tdiag * (1 + 1e-9):
            raise ToolpathError(
                f"implausible extent: the tool tips span {dims} mm (diagonal {diag:.1f} mm), more than the machine "
                f"travel X {tspan[0]:g} x Y {tspan[1]:g} x Z {tspan[2]:g} mm (diagonal {tdiag:.1f} mm) can reach"
                + inch_note,
                path,
                None,
            )
    elif declared_inch and diag > PLAUSIBLE_INCH_DIAGONAL_MM:
        warn(path, f"implausible extent for inches: the tool tips span {dims} mm (diagonal {diag:.1f} mm)" + inch_note)
