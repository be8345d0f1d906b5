"""APT / CL data (CLDATA source as written by CAM post-processors).

Accepted statements (case-insensitive, spaces around ``/`` and ``,`` allowed):

``GOTO/x,y,z[,i,j,k]``
    One block. With three values the tool axis is the modal ``TLAXIS/``
    vector, (0, 0, 1) by default (3-axis). Any other count is an error.
``FEDRAT/f`` ``FEDRAT/MMPM,f`` ``FEDRAT/f,MMPM`` ``FEDRAT/IPM,f`` ``FEDRAT/f,IPM``
    Modal feed. A bare value is in units per minute of the current ``UNITS``
    (mm/min, or in/min under ``UNITS/INCHES``). Per-revolution feeds
    (``MMPR``, ``IPR``) are refused: they need the spindle speed.
``RAPID``
    The next GOTO is a rapid move (its ``feed`` is null); the modal feed
    comes back on the GOTO after it.
``UNITS/MM`` ``UNITS/INCHES`` (``INCH``)
    Inches are converted to mm. A GOTO in other units than the earlier
    GOTOs (a units change in the middle of the motion) is an error reported
    at the UNITS line; so is any other unit word.
``TLAXIS/i,j,k``
    Modal tool axis for three-value GOTOs.
``$$ ...``
    Comment, anywhere on a line. A line ending in a single ``$`` continues on
    the next line; errors report the line where the statement starts.

Tolerated and ignored: PARTNO, CUTTER, LOADTL, SPINDL, COOLNT, FINI, END,
MULTAX, INTOL, OUTOL, TOLER, PPRINT, INSERT, MACHIN, FROM, ... (every other
major word; unknown words raise one warning listing them).
"""

from __future__ import annotations

import math
import os
import re
import warnings
from pathlib import Path

import numpy as np
import polars as pl

from ._common import MM_PER_INCH, REVERSAL_ANGLE_DEG, ToolpathError, finish

#: Major words read without a warning although they carry no motion.
KNOWN_IGNORED = frozenset(
    """PARTNO CUTTER LOADTL SPINDL COOLNT FINI END MULTAX INTOL OUTOL TOLER PPRINT INSERT
    MACHIN FROM TPRINT REMARK SELECT ORIGIN OPSKIP CYCLE DISPLY CLRSRF STOP OPSTOP TOOLNO
    TURRET PITCH HEAD MODE CUTCOM LINTOL AUTOPS CALSUB DELAY SET RETRCT PLABEL ROTABL ROTATE
    OPNAME OPERATION TOOLPATH MSYS CLEARP WAIT TRANS DEFSUB ENDSUB NOPOST LEADER REWIND
    SEQNO COUPLE POSITN""".split()
)

_NUM = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?$")
_WORD = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def _number(tok: str, path, line: int, what: str) -> float:
    t = tok.strip()
    if not _NUM.match(t):
        raise ToolpathError(f"malformed number {tok.strip()!r} in {what}", path, line)
    v = float(t.replace("d", "e").replace("D", "e"))
    if not math.isfinite(v):
        raise ToolpathError(f"non-finite number {tok.strip()!r} in {what}", path, line)
    return v


def _statements(text: str):
    """Yield (first line number, statement text) with comments stripped and
    ``$`` continuations joined."""
    pending: list[str] = []
    start = 0
    for no, raw in enumerate(text.splitlines(), start=1):
        body = raw.split("$$", 1)[0].rstrip()
        if not pending:
            start = no
        if body.endswith("$"):
            pending.append(body[:-1])
            continue
        pending.append(body)
        stmt = " ".join(p.strip() for p in pending).strip()
        pending = []
        if stmt:
            yield start, stmt
    if pending:
        stmt = " ".join(p.strip() for p in pending).strip()
        if stmt:
            yield start, stmt


def read_apt(path: str | os.PathLike[str], *, reversal_angle: float | None = REVERSAL_ANGLE_DEG) -> pl.DataFrame:
    """Read an APT/CL file; see the module docstring for the dialect."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    scale = 1.0  # mm per file unit
    units_set_at: int | None = None
    motion_scale: float | None = None
    feed_mm_min = math.nan  # modal, mm/min
    rapid_next = False
    axis = (0.0, 0.0, 1.0)
    lines: list[int] = []
    xyz: list[tuple[float, float, float]] = []
    ijk: list[tuple[float, float, float]] = []
    feeds: list[float] = []
    rapids: list[bool] = []
    unknown: dict[str, int] = {}

    for line, stmt in _statements(text):
        if "/" in stmt:
            major, _, rest = stmt.partition("/")
        else:
            major, rest = stmt, ""
        major = major.strip().upper()
        if not _WORD.match(major):
            raise ToolpathError(f"cannot parse statement {stmt!r}", path, line)
        args = [a.strip() for a in rest.split(",")] if rest.strip() else []

        if major == "GOTO":
            if len(args) not in (3, 6):
                raise ToolpathError(f"GOTO needs 3 (x,y,z) or 6 (x,y,z,i,j,k) values, got {len(args)}", path, line)
            v = [_number(a, path, line, "GOTO") for a in args]
            if motion_scale is None:
                motion_scale = scale
            elif scale != motion_scale:
                raise ToolpathError("unit mismatch: UNITS changed after motion in other units", path, units_set_at)
            lines.append(line)
            xyz.append((v[0] * scale, v[1] * scale, v[2] * scale))
            ijk.append(tuple(v[3:6]) if len(v) == 6 else axis)  # type: ignore[arg-type]
            feeds.append(math.nan if rapid_next else feed_mm_min / 1000.0)
            rapids.append(rapid_next)
            rapid_next = False
        elif major == "FEDRAT":
            feed_mm_min = _fedrat(args, scale, path, line)
        elif major == "RAPID":
            rapid_next = True
        elif major == "UNITS":
            if len(args) != 1:
                raise ToolpathError("UNITS needs one word (MM or INCHES)", path, line)
            word = args[0].upper()
            if word in ("MM", "MILLIMETERS", "MILLIMETRES"):
                new = 1.0
            elif word in ("INCHES", "INCH", "IN"):
                new = MM_PER_INCH
            else:
                raise ToolpathError(f"unknown units {args[0]!r} (use MM or INCHES)", path, line)
            if new != scale:
                units_set_at = line
            scale = new
        elif major == "TLAXIS":
            if len(args) != 3:
                raise ToolpathError("TLAXIS needs 3 values (i,j,k)", path, line)
            axis = tuple(_number(a, path, line, "TLAXIS") for a in args)  # type: ignore[assignment]
        elif major not in KNOWN_IGNORED:
            unknown.setdefault(major, line)

    if unknown:
        listing = ", ".join(f"{w} (line {ln})" for w, ln in unknown.items())
        warnings.warn(f"{path}: ignored unknown APT statements: {listing}", stacklevel=3)
    if not lines:
        raise ToolpathError("no GOTO blocks", path, None)
    return finish(
        path,
        lines,
        np.array(xyz),
        np.array(ijk),
        np.array(feeds),
        np.array(rapids),
        reversal_angle=reversal_angle,
    )


def _fedrat(args: list[str], scale: float, path, line: int) -> float:
    """FEDRAT arguments → mm/min."""
    if not args:
        raise ToolpathError("FEDRAT needs a value", path, line)
    words = [a.upper() for a in args if _WORD.match(a)]
    nums = [a for a in args if not _WORD.match(a)]
    if len(nums) != 1 or len(words) > 1:
        raise ToolpathError(f"cannot read FEDRAT/{','.join(args)}", path, line)
    value = _number(nums[0], path, line, "FEDRAT")
    word = words[0] if words else None
    if word is None:
        factor = scale
    elif word == "MMPM":
        factor = 1.0
    elif word == "IPM":
        factor = MM_PER_INCH
    elif word in ("MMPR", "IPR"):
        raise ToolpathError(f"per-revolution feed FEDRAT/{word} is not supported", path, line)
    else:
        raise ToolpathError(f"unknown feed unit {word!r} (use MMPM or IPM)", path, line)
    if value <= 0:
        raise ToolpathError(f"feed must be positive, got {value:g}", path, line)
    return value * factor


def write_apt(
    df: pl.DataFrame,
    path: Path,
    *,
    decimals: int = 6,
    comments: list[str] | None = None,
    partno: str | None = None,
    cutter: tuple[float, ...] | None = None,
) -> None:
    """Write ``UNITS/MM``, ``FEDRAT/MMPM,f`` on feed changes, ``RAPID`` before
    blocks with a null feed and one six-value ``GOTO`` per block."""
    vd = decimals + 3
    out: list[str] = []
    for c in comments or []:
        out.extend(f"$$ {ln}".rstrip() for ln in str(c).splitlines() or [""])
    if partno:
        out.append(f"PARTNO/{partno}")
    out.append("UNITS/MM")
    if cutter:
        out.append("CUTTER/" + ",".join(_fmt(v, decimals) for v in cutter))
    out.append("MULTAX/ON")
    x, y, z, i, j, k = (df[c].to_numpy() for c in "xyzijk")
    feed = df["feed"].to_numpy() if "feed" in df.columns else np.full(len(x), np.nan)
    feed = np.where(np.isnan(feed.astype(float)), np.nan, feed.astype(float))
    last_feed = None
    for r in range(len(x)):
        f = feed[r]
        if math.isnan(f):
            out.append("RAPID")
        else:
            ftxt = _fmt(f * 1000.0, 4)
            if ftxt != last_feed:
                out.append(f"FEDRAT/MMPM,{ftxt}")
                last_feed = ftxt
        out.append(
            "GOTO/"
            + ",".join([_fmt(x[r], decimals), _fmt(y[r], decimals), _fmt(z[r], decimals)])
            + ","
            + ",".join([_fmt(i[r], vd), _fmt(j[r], vd), _fmt(k[r], vd)])
        )
    out.append("FINI")
    path.write_text("\n".join(out) + "\n", encoding="utf-8")


def _fmt(v: float, decimals: int) -> str:
    s = f"{float(v):.{decimals}f}"
    if s.startswith("-") and float(s) == 0.0:
        s = s[1:]  # no "-0.000"
    return s
