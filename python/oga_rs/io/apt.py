"""APT / CL data (CLDATA source as written by CAM post-processors).

One reader for the dialects of Siemens NX (CLSF), Creo (Pro/CLfile, GPOST
CL), CATIA (aptsource) and SolidWorks CAM / CAMWorks; the differences are
data (the forms each statement takes), not separate code paths. Statements
are case-insensitive, spaces around ``/`` and ``,`` are allowed.

Lines and comments
    ``$$`` starts a comment; a comment whose text ends in a single ``$``
    continues on the next line (Creo's ``$$-> CSYS / ... $``). A statement
    ending in ``$`` continues on the next line; errors report the line where
    it starts. ``REMARK``, ``PPRINT``, ``INSERT``, ``TPRINT``, ``PARTNO``
    carry free text, with or without a slash. A line of bare numbers right
    after a GOTO is a further point of that GOTO (Creo's point lists).

Motion
    ``GOTO/x,y,z[,i,j,k]``: one move. Three values keep the current tool
    axis (the last one programmed by a six-value GOTO or ``TLAXIS/``,
    (0, 0, 1) at the start). ``FROM/x,y,z[,i,j,k]``: the start position (a
    rapid row). ``GODLTA/dx,dy,dz`` or ``GODLTA/d`` (along the tool axis):
    an incremental move. ``RAPID`` (or a bare ``RAPTO``) makes the next move
    a rapid (``motion = "rapid"``, feed null).
``CIRCLE/``
    The arc from the current position to the point of the next GOTO (to
    each point of it, for a Creo point list), about the centre, counter-
    clockwise about the axis (right-hand rule), sampled within the reader's
    chordal tolerance: NX ``CIRCLE/x,y,z,i,j,k,r,tol,ratio,dia,crad[,TIMES,n]``
    (11 values; ``TIMES,n``: the end point is reached on the n-th turn),
    Creo ``CIRCLE/x,y,z,i,j,k,r`` (7 values, often on a ``$`` continuation),
    CAMWorks ``CIRCLE/x,y,z,i,j,k`` (6 values, radius from the start point).
    An end point on the start angle is a full circle. A point off the circle
    or a radius that does not match the start point is refused.
``CYCLE/``
    Drilling cycles, each following GOTO being a hole's cycle point (top of
    the hole) with the tool axis as drilling direction: rapid to the cycle
    point + clearance along the axis, feed to the cycle point − depth,
    retract to the clearance point (rapid; at feed for TAP, BORE, REAM).
    ``CYCLE/DEEP`` pecks with STEP, rapid back to the clearance point after
    each peck and rapid down to the previous peck depth; ``CYCLE/DEEP2`` and
    ``BRKCHP`` (chip breaking) feed peck by peck without leaving the hole
    (the control's small back-off is not in the file and not modelled).
    Forms: ``CYCLE/DRILL,d,MMPM,f,c`` (positional: depth, feed, clearance,
    ISO 4343:1978 style), keyword couplets ``DEPTH,d  STEP,s (INCR)  CLEAR,c
    (RAPTO)  MMPM|IPM|MMPR|IPR,f  DWELL,t``, ``CYCLE/DRILL,DEEP,...``;
    ``CYCLE/OFF`` ends it, ``CYCLE/ON`` resumes the last one. Other cycle
    types are refused.
Frames
    ``MSYS/x,y,z,xi,xj,xk,yi,yj,yk`` (origin, X and Y axes) and ``CSYS/``
    with 12 values (3×4 matrix by rows: R | origin) give the frame the
    following points are written in. The table is in the first frame of the
    file (the one its first GOTO is written in: what the post-processor
    sends to the machine); points and axes under a later, different frame
    are converted into it. A frame whose axes are not orthonormal is refused.
Units and feeds
    ``UNITS/MM|INCHES`` and ``UNIT/MM|INCH``: inches are converted to mm; a
    units change between moves is refused. ``FEDRAT/f`` (units per minute of
    the file), ``FEDRAT/MMPM,f`` ``FEDRAT/f,MMPM`` ``IPM``, ``MMPR``/``IPR``
    (per revolution, times the last ``SPINDL/`` speed; refused without one).
Operations
    ``TOOL PATH/name,...`` (NX) starts the operation ``name`` (the
    ``operation`` column), ``END-OF-PATH`` ends it.

Refused by name (they move the tool and are not interpreted): NURBS/ with
KNOT/ and CNTRL/ (NX spline output), MOVNRB (Creo), GOFWD, GOLFT, GORGT,
GOBACK, GOUP, GODOWN, GOHOME, INDIRV, INDIRP, TRACUT, COPY, INDEX, ROTABL,
ROTHED, ROTATE, RETRCT, THREAD, PREFUN, a non-zero ORIGIN. Known records
that move nothing (PARTNO, MACHIN, CUTTER, TLDATA, LOADTL, LOAD, SPINDL,
COOLNT, PAINT, PPWORD, CAMERA, INTOL, OUTTOL, ...) are read silently;
unknown major words are ignored with one collected warning listing them.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import polars as pl

from .. import _core
from ._common import (
    CHORD_TOLERANCE,
    MAX_ABS_NUMBER,
    MM_PER_INCH,
    REVERSAL_ANGLE_DEG,
    ToolpathError,
    check_extent,
    finish,
    warn,
)
from ._path import PathBuilder

#: Major words read without a warning: they move nothing.
KNOWN_IGNORED = frozenset(
    """PARTNO CUTTER LOADTL LOAD SPINDL COOLNT FINI END INTOL OUTOL OUTTOL TOLER PPRINT INSERT
    MACHIN TPRINT REMARK SELECT OPSKIP DISPLY CLRSRF STOP OPSTOP TOOLNO TURRET PITCH HEAD MODE
    LINTOL AUTOPS DELAY PLABEL OPNAME OPERATION TOOLPATH CLEARP WAIT NOPOST LEADER REWIND
    SEQNO PAINT PPWORD CAMERA TLDATA AUXFUN CLAMP TMARK DRESS THICK PPFUN OPTYPE COMMENT
    ORIENT MCS_NAME TOOLCHG FEEDS SPEEDS OPSTOP DWELL PLUNGE CUTCOM FLUSH COOLANT LPRINT""".split()
)

#: Motion statements this reader does not interpret: refused with these hints.
REFUSED_MOTION = {
    "NURBS": "NX spline output (NURBS/ with KNOT/ and CNTRL/) is not interpreted; "
    "write the CLSF with linear/circular output (no 'Output NURBS')",
    "KNOT": "NX spline output (NURBS/ with KNOT/ and CNTRL/) is not interpreted; "
    "write the CLSF with linear/circular output (no 'Output NURBS')",
    "CNTRL": "NX spline output (NURBS/ with KNOT/ and CNTRL/) is not interpreted; "
    "write the CLSF with linear/circular output (no 'Output NURBS')",
    "MOVNRB": "Creo NURBS output (MOVNRB) is not interpreted; set OUTPUT_3DNURBS to NO",
    "GOHOME": "GOHOME moves to the machine's home position, which the file does not give; remove it or use GOTO",
    "TRACUT": "TRACUT transforms the following motion; write the transformed GOTOs instead",
    "COPY": "COPY repeats motion; write the repeated GOTOs instead",
    "INDEX": "INDEX/COPY repeats motion; write the repeated GOTOs instead",
    "ROTABL": "ROTABL turns a rotary table; write the motion as GOTOs with tool axes",
    "ROTHED": "ROTHED turns the head; write the motion as GOTOs with tool axes",
    "ROTATE": "ROTATE turns the machine; write the motion as GOTOs with tool axes",
    "RETRCT": "RETRCT retracts by a machine-defined amount; write the retract as a GOTO",
    "THREAD": "THREAD is a turning motion; not supported",
    "PREFUN": "PREFUN passes raw G codes to the control that may move the tool; remove it or write GOTOs",
    "SPLINE": "spline motion is not interpreted; write linear/circular output",
}
for _w in (
    "GOFWD",
    "GOLFT",
    "GORGT",
    "GOBACK",
    "GOUP",
    "GODOWN",
    "INDIRV",
    "INDIRP",
    "PSIS",
    "GO",
    "TLON",
    "TLLFT",
    "TLRGT",
    "OFFSET",
    "POCKET",
):
    REFUSED_MOTION[_w] = (
        f"{_w} is APT part-programming geometry (surfaces, drive directions), not CL data; post the CL file"
    )

#: Statements whose argument is free text (no parsing of numbers).
TEXT_WORDS = frozenset({"REMARK", "PPRINT", "INSERT", "TPRINT", "PARTNO", "LPRINT", "COMMENT", "OPNAME"})

_NUM = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?$")
_WORD = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_MAJOR = re.compile(r"^[A-Z][A-Z0-9_\-]*(?: [A-Z][A-Z0-9_\-]*)*$")
_LEADING_NUMBER = re.compile(r"^[+-]?(?:\d|\.\d)")

_CYCLE_KINDS = {
    "DRILL": ("drill", True),
    "FACE": ("drill", True),
    "SPOT": ("drill", True),
    "DEEP": ("deep", True),
    "DEEP2": ("chip", True),
    "BRKCHP": ("chip", True),
    "TAP": ("drill", False),
    "BORE": ("drill", False),
    "REAM": ("drill", False),
}
_CYCLE_VALUE_WORDS = {"DEPTH", "STEP", "INCR", "CLEAR", "RAPTO", "DWELL", "MMPM", "IPM", "MMPR", "IPR"}


def _number(tok: str, path, line: int, what: str) -> float:
    try:  # fast path: plain decimal numbers (float() also takes inf, nan and 1_0: checked below)
        v = float(tok)
        if abs(v) <= MAX_ABS_NUMBER and "_" not in tok:
            return v
    except ValueError:
        pass
    t = tok.strip()
    if not _NUM.match(t):
        raise ToolpathError(f"malformed number {t!r} in {what}", path, line)
    v = float(t.replace("d", "e").replace("D", "e"))
    if not math.isfinite(v):
        raise ToolpathError(f"non-finite number {t!r} in {what}", path, line)
    if abs(v) > MAX_ABS_NUMBER:
        raise ToolpathError(f"number {t!r} in {what} is out of range (|value| > {MAX_ABS_NUMBER:g})", path, line)
    return v


def _statements(text: str):
    """Yield (first line number, statement text) with comments stripped,
    ``$`` continuations joined and continued ``$$`` comments skipped."""
    pending: list[str] = []
    start = 0
    comment_goes_on = False
    for no, raw in enumerate(text.splitlines(), start=1):
        if comment_goes_on:
            comment_goes_on = _continues(raw)
            continue
        body, sep, comment = raw.partition("$$")
        if sep and _continues(comment):
            comment_goes_on = True
        body = body.rstrip()
        if body.endswith("$"):
            if not pending:
                start = no
            pending.append(body[:-1])
            continue
        if pending:  # the last line of a continued statement
            pending.append(body)
            stmt = " ".join(p.strip() for p in pending).strip()
            pending = []
            if stmt:
                yield start, stmt
            continue
        stmt = body.lstrip()  # a one-line statement (most of them)
        if stmt:
            yield no, stmt
    if pending:
        stmt = " ".join(p.strip() for p in pending).strip()
        if stmt:
            yield start, stmt


def _continues(text: str) -> bool:
    t = text.rstrip()
    return t.endswith("$") and not t.endswith("$$")


class _Frame:
    """Rotation R (columns: the frame's axes) and origin o: p_abs = R p + o."""

    __slots__ = ("r", "o", "line")

    def __init__(self, r: np.ndarray, o: np.ndarray, line: int | None):
        self.r, self.o, self.line = r, o, line

    def same(self, other: _Frame) -> bool:
        return bool(
            np.allclose(self.r, other.r, atol=1e-12, rtol=0) and np.allclose(self.o, other.o, atol=1e-12, rtol=0)
        )


_IDENTITY = _Frame(np.eye(3), np.zeros(3), None)


def _frame(major: str, vals: list[float], scale: float, path, line: int) -> _Frame:
    if major == "MSYS":
        if len(vals) != 9:
            raise ToolpathError(f"MSYS needs 9 values (origin, X axis, Y axis), got {len(vals)}", path, line)
        o = np.array(vals[0:3]) * scale
        xa, ya = np.array(vals[3:6]), np.array(vals[6:9])
        r = np.column_stack([xa, ya, np.cross(xa, ya)])
    else:
        if len(vals) != 12:
            raise ToolpathError(f"{major} needs 12 values (3x4 matrix by rows), got {len(vals)}", path, line)
        m = np.array(vals).reshape(3, 4)
        r, o = m[:, :3], m[:, 3] * scale
    err = np.abs(r.T @ r - np.eye(3)).max()
    if err > 1e-4 or np.linalg.det(r) < 0:
        raise ToolpathError(
            f"{major}: the frame's axes are not orthonormal and right-handed (error {err:.3g})", path, line
        )
    u, _, vt = np.linalg.svd(r)  # remove print rounding
    return _Frame(u @ vt, o, line)


def read_apt(
    path: str | os.PathLike[str],
    *,
    reversal_angle: float | None = REVERSAL_ANGLE_DEG,
    chord_tolerance: float = CHORD_TOLERANCE,
    travel=None,
) -> pl.DataFrame:
    """Read an APT/CL file; see the module docstring for the dialect."""
    text = Path(path).read_text(encoding="utf-8-sig", errors="replace")
    out = PathBuilder(path, chord_tolerance)
    scale = 1.0  # mm per file unit
    units_set_at: int | None = None
    motion_scale: float | None = None
    feed_mm_min = math.nan  # modal, mm/min
    spindle_rpm: float | None = None
    rapid_next = False
    axis = (0.0, 0.0, 1.0)
    pos: tuple[float, float, float] | None = None
    op: str | None = None
    frame = _IDENTITY
    ref_frame: _Frame | None = None
    frame_note: list[int] = []
    circle = None  # pending CIRCLE: (line, centre, axis, radius, turns)
    circle_used = False  # the pending CIRCLE was applied to the last GOTO
    cycle = None  # active cycle dict
    last_cycle = None
    last_goto_nvals = 0  # values per point of the last GOTO (0: the last statement was not a GOTO)
    unknown: dict[str, int] = {}

    def to_ref(p, u):
        """Point and axis from the current frame into the table's frame."""
        nonlocal ref_frame
        if ref_frame is None:
            ref_frame = frame
        if frame is ref_frame or frame.same(ref_frame):
            return p, u
        if not frame_note:
            frame_note.append(frame.line or 0)
        pa = frame.r @ np.asarray(p) + frame.o
        ua = frame.r @ np.asarray(u)
        pr = ref_frame.r.T @ (pa - ref_frame.o)
        ur = ref_frame.r.T @ ua
        return (float(pr[0]), float(pr[1]), float(pr[2])), (float(ur[0]), float(ur[1]), float(ur[2]))

    def check_units(line):
        nonlocal motion_scale
        if motion_scale is None:
            motion_scale = scale
        elif scale != motion_scale:
            raise ToolpathError("unit mismatch: UNITS changed after motion in other units", path, units_set_at)

    def feed_now():
        return feed_mm_min / 1000.0

    def goto_point(line, v):
        """One point of a GOTO (or FROM): a move, an arc end, or a hole."""
        nonlocal pos, axis, rapid_next, circle
        check_units(line)
        p = (v[0] * scale, v[1] * scale, v[2] * scale)
        u = (v[3], v[4], v[5]) if len(v) == 6 else axis
        p, u = to_ref(p, u) if len(v) == 6 else (to_ref(p, u)[0], axis)
        if cycle is not None:
            if rapid_next:
                raise ToolpathError("RAPID inside an active CYCLE: end it with CYCLE/OFF first", path, line)
            _hole(out, cycle, line, p, u, pos, op, path)
            pos = p
            axis = u
            return
        if circle is not None:
            if rapid_next:
                raise ToolpathError("RAPID after CIRCLE: a circular move cannot be a rapid", path, line)
            if pos is None:
                raise ToolpathError("CIRCLE with no start point (no GOTO before it)", path, circle[0])
            cl, centre, cax, radius, turns = circle
            out.arc(
                line,
                pos,
                p,
                centre,
                cax,
                axis,
                u,
                feed_now(),
                op,
                radius=radius,
                extra_turns=turns,
                what=f"CIRCLE (line {cl})",
            )
        else:
            out.move(line, p, u, math.nan if rapid_next else feed_now(), rapid_next, op)
        rapid_next = False
        pos, axis = p, u

    for line, stmt in _statements(text):
        if stmt.startswith("CIRCLE/"):  # the arc record as posts write it: no generic statement parsing
            last_goto_nvals = 0
            if cycle is not None:
                raise ToolpathError("CIRCLE inside an active CYCLE", path, line)
            circle, circle_used = _circle_text(stmt[7:], scale, path, line, to_ref), False
            continue
        if _LEADING_NUMBER.match(stmt):
            if not last_goto_nvals:
                raise ToolpathError(f"a line of numbers outside a GOTO: {stmt[:40]!r}", path, line)
            args = [a.strip() for a in stmt.split(",")]
            if len(args) % last_goto_nvals:
                raise ToolpathError(
                    f"GOTO point list: {len(args)} values, not a multiple of {last_goto_nvals}", path, line
                )
            vals = [_number(a, path, line, "GOTO") for a in args]
            for s in range(0, len(vals), last_goto_nvals):
                goto_point(line, vals[s : s + last_goto_nvals])
            continue
        if "/" in stmt:
            major, _, rest = stmt.partition("/")
        else:
            major, _, rest = stmt.partition(" ")
        major = " ".join(major.upper().split())
        first = major.split(" ", 1)[0] if major else ""
        if first in TEXT_WORDS:
            last_goto_nvals = 0
            continue
        if not _MAJOR.match(major):
            raise ToolpathError(f"cannot parse statement {stmt[:60]!r}", path, line)
        args = [a.strip() for a in rest.split(",")] if rest.strip() else []
        if major != "GOTO":
            last_goto_nvals = 0

        if major == "GOTO":
            if circle_used:
                circle, circle_used = None, False
            if len(args) not in (3, 6):
                raise ToolpathError(f"GOTO needs 3 (x,y,z) or 6 (x,y,z,i,j,k) values, got {len(args)}", path, line)
            goto_point(line, [_number(a, path, line, "GOTO") for a in args])
            last_goto_nvals = len(args)
            circle_used = circle is not None  # a CIRCLE applies to this GOTO and its point-list lines
            continue
        if circle_used:
            circle, circle_used = None, False
        if major == "FROM":
            if len(args) not in (3, 6):
                raise ToolpathError(f"FROM needs 3 or 6 values, got {len(args)}", path, line)
            v = [_number(a, path, line, "FROM") for a in args]
            rapid_next = True
            goto_point(line, v)
        elif major == "GODLTA":
            if pos is None:
                raise ToolpathError("GODLTA with no start point (no GOTO before it)", path, line)
            v = [_number(a, path, line, "GODLTA") for a in args]
            if len(v) == 1:
                d = tuple(v[0] * scale * c for c in axis)
            elif len(v) == 3:
                d = to_ref((v[0] * scale, v[1] * scale, v[2] * scale), axis)[0]
                o = to_ref((0.0, 0.0, 0.0), axis)[0]
                d = (d[0] - o[0], d[1] - o[1], d[2] - o[2])
            else:
                raise ToolpathError(f"GODLTA needs 1 or 3 values, got {len(v)}", path, line)
            if circle is not None or cycle is not None:
                raise ToolpathError("GODLTA under CIRCLE or CYCLE is not supported", path, line)
            check_units(line)
            p = (pos[0] + d[0], pos[1] + d[1], pos[2] + d[2])
            out.move(line, p, axis, math.nan if rapid_next else feed_now(), rapid_next, op)
            rapid_next = False
            pos = p
        elif major == "FEDRAT":
            feed_mm_min = _fedrat(args, scale, spindle_rpm, path, line)
        elif major in ("RAPID", "RAPTO"):
            if args:
                raise ToolpathError(f"{major} with values is not supported (use RAPID, then GOTO)", path, line)
            rapid_next = True
        elif major in ("UNITS", "UNIT"):
            if len(args) != 1:
                raise ToolpathError(f"{major} needs one word (MM or INCHES)", path, line)
            word = args[0].upper()
            if word in ("MM", "MILLIMETERS", "MILLIMETRES", "METRIC"):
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
            t = [_number(a, path, line, "TLAXIS") for a in args]
            axis = to_ref((0.0, 0.0, 0.0), (t[0], t[1], t[2]))[1]
        elif major == "MULTAX":
            pass  # the tool axis is carried by the GOTOs either way
        elif major == "SPINDL":
            spindle_rpm = _spindle(args, spindle_rpm, path, line)
        elif major == "CIRCLE":
            if cycle is not None:
                raise ToolpathError("CIRCLE inside an active CYCLE", path, line)
            circle = _circle(args, scale, path, line, to_ref)
        elif major == "CYCLE":
            word = args[0].upper() if args else ""
            if word == "OFF":
                cycle = None
            elif word == "ON":
                if last_cycle is None:
                    raise ToolpathError("CYCLE/ON with no earlier cycle", path, line)
                cycle = last_cycle
            else:
                cycle = _cycle(args, scale, feed_mm_min, spindle_rpm, path, line)
                last_cycle = cycle
        elif major in ("MSYS", "CSYS"):
            vals = [_number(a, path, line, major) for a in args]
            frame = _frame(major, vals, scale, path, line)
        elif major == "TOOL PATH":
            op = args[0] if args and args[0] else None
        elif major == "END-OF-PATH":
            op = None
        elif major == "ORIGIN":
            vals = [_number(a, path, line, "ORIGIN") for a in args]
            if any(v != 0.0 for v in vals):
                raise ToolpathError(
                    "ORIGIN shifts the following motion; a non-zero ORIGIN is not supported", path, line
                )
        elif first in REFUSED_MOTION or major in REFUSED_MOTION:
            raise ToolpathError(REFUSED_MOTION[major if major in REFUSED_MOTION else first], path, line)
        elif first not in KNOWN_IGNORED and major not in KNOWN_IGNORED:
            unknown.setdefault(major, line)

    if circle is not None and not circle_used:
        raise ToolpathError("CIRCLE without a following GOTO (end point)", path, circle[0])
    if unknown:
        listing = ", ".join(f"{w} (line {ln})" for w, ln in unknown.items())
        warn(path, f"ignored unknown APT statements (no motion interpreted from them): {listing}")
    if frame_note:
        warn(
            path, f"frame changed at line {frame_note[0]}: later points were converted into the frame of the first GOTO"
        )
    if not len(out):
        raise ToolpathError("no GOTO blocks", path, None)
    lines, xyz, ijk, _rot, feed, rapid, exempt, ops = out.arrays()
    check_extent(path, xyz, lines, motion_scale == MM_PER_INCH, travel)
    return finish(path, lines, xyz, ijk, feed, rapid, reversal_angle=reversal_angle, operation=ops, exempt=exempt)


def _spindle(args: list[str], current: float | None, path, line: int) -> float | None:
    """SPINDL/[RPM,]n[,CLW|CCLW] → rpm; ON keeps, OFF and surface speeds clear it."""
    words = [a.upper() for a in args if _WORD.match(a)]
    nums = [a for a in args if a and not _WORD.match(a)]
    if "OFF" in words:
        return None
    if "SFM" in words or "SMM" in words:
        return None  # surface speed: no rpm for per-revolution feeds
    if not nums:
        return current
    v = _number(nums[0], path, line, "SPINDL")
    return abs(v) if v != 0 else None


def _fedrat(args: list[str], scale: float, rpm: float | None, path, line: int) -> float:
    """FEDRAT arguments → mm/min."""
    if not args:
        raise ToolpathError("FEDRAT needs a value", path, line)
    words = [a.upper() for a in args if _WORD.match(a)]
    nums = [a for a in args if not _WORD.match(a)]
    if len(nums) != 1 or len(words) > 1:
        raise ToolpathError(f"cannot read FEDRAT/{','.join(args)}", path, line)
    value = _number(nums[0], path, line, "FEDRAT")
    return _feed_value(value, words[0] if words else None, scale, rpm, path, line, "FEDRAT")


def _feed_value(value: float, word: str | None, scale: float, rpm: float | None, path, line: int, what: str) -> float:
    if word is None:
        factor = scale
    elif word == "MMPM":
        factor = 1.0
    elif word == "IPM":
        factor = MM_PER_INCH
    elif word in ("MMPR", "IPR"):
        if rpm is None:
            raise ToolpathError(
                f"per-revolution feed {what} {word} needs the spindle speed: no SPINDL/ rpm before it", path, line
            )
        factor = rpm * (1.0 if word == "MMPR" else MM_PER_INCH)
    else:
        raise ToolpathError(f"unknown feed unit {word!r} (use MMPM, IPM, MMPR or IPR)", path, line)
    if value <= 0:
        raise ToolpathError(f"feed must be positive, got {value:g}", path, line)
    return value * factor


def _plain(v: list[float]) -> bool:
    """All values finite and within MAX_ABS_NUMBER (min/max skip a NaN that is not first: the sum is NaN then)."""
    total = sum(v)
    return total == total and -MAX_ABS_NUMBER <= min(v) and max(v) <= MAX_ABS_NUMBER


def _circle_text(rest: str, scale: float, path, line: int, to_ref):
    """CIRCLE from the text after ``CIRCLE/``: :func:`_circle` of its arguments.

    The common record (6, 7 or 11 plain numbers) is converted in the core
    (``plain_numbers.rs``: the same values as ``float``); any other goes the
    checked way, which names what is wrong."""
    v = _core.plain_numbers(rest, MAX_ABS_NUMBER)
    if v is not None and len(v) in (6, 7, 11):
        return _circle_values(v, scale, path, line, to_ref, 0)
    args = [a.strip() for a in rest.split(",")] if rest.strip() else []
    return _circle(args, scale, path, line, to_ref)


def _circle(args: list[str], scale: float, path, line: int, to_ref):
    """CIRCLE arguments → (line, centre, axis, radius or None, extra turns)."""
    turns = 0
    if len(args) in (6, 7, 11):  # the common case, all numbers: no TIMES word to look for
        try:
            v = list(map(float, args))
        except ValueError:
            v = None
        # float() also takes inf, nan and 1_0: those go the checked way below (a NaN fails both bounds)
        if v is not None and _plain(v) and "_" not in "".join(args):
            return _circle_values(v, scale, path, line, to_ref, turns)
    a = list(args)
    up = [t.upper() for t in a]
    if "TIMES" in up:
        at = up.index("TIMES")
        if at + 1 >= len(a):
            raise ToolpathError("CIRCLE: TIMES needs a count", path, line)
        n = _number(a[at + 1], path, line, "CIRCLE TIMES")
        if n != int(n) or n < 1:
            raise ToolpathError(f"CIRCLE: TIMES needs a whole count >= 1, got {a[at + 1]}", path, line)
        turns = int(n) - 1
        a = a[:at] + a[at + 2 :]
    if len(a) not in (6, 7, 11):
        raise ToolpathError(
            f"CIRCLE needs 6 (CAMWorks: centre, axis), 7 (Creo: + radius) or 11 (NX: + radius, tolerances, tool) "
            f"values, got {len(a)}",
            path,
            line,
        )
    v = [_number(t, path, line, "CIRCLE") for t in a]
    return _circle_values(v, scale, path, line, to_ref, turns)


def _circle_values(v: list[float], scale: float, path, line: int, to_ref, turns: int):
    """The checked CIRCLE values (6, 7 or 11 numbers) → (line, centre, axis, radius or None, extra turns)."""
    centre = (v[0] * scale, v[1] * scale, v[2] * scale)
    n = (v[3], v[4], v[5])
    norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if abs(norm - 1.0) > 1e-3:
        raise ToolpathError(f"CIRCLE: axis ({v[3]:g}, {v[4]:g}, {v[5]:g}) is not a unit vector", path, line)
    centre, n = to_ref(centre, n)
    radius = v[6] * scale if len(v) >= 7 else None
    if radius is not None and radius <= 0:
        raise ToolpathError(f"CIRCLE: radius must be positive, got {v[6]:g}", path, line)
    return (line, centre, n, radius, turns)


def _cycle(args: list[str], scale: float, modal_feed: float, rpm: float | None, path, line: int) -> dict:
    """CYCLE arguments → {kind, depth, step, clear, feed (mm/min), rapid_out}."""
    up = [a.upper() for a in args]
    if not up or up[0] not in _CYCLE_KINDS:
        raise ToolpathError(
            f"CYCLE/{args[0] if args else ''}: unsupported cycle (read: DRILL, FACE, SPOT, DEEP, DEEP2, BRKCHP, TAP, "
            "BORE, REAM, OFF, ON); expand it into GOTOs in the post-processor",
            path,
            line,
        )
    kind, rapid_out = _CYCLE_KINDS[up[0]]
    rest = list(zip(args[1:], up[1:]))
    if rest and rest[0][1] in ("DEEP", "BRKCHP"):
        kind = "deep" if rest[0][1] == "DEEP" else "chip"
        rest = rest[1:]
    vals: dict[str, float] = {}
    feed_word = None
    feed_val = None
    positional: list[float] = []
    i = 0
    while i < len(rest):
        tok, word = rest[i]
        if word in _CYCLE_VALUE_WORDS:
            if i + 1 >= len(rest) or not _NUM.match(rest[i + 1][0]):
                raise ToolpathError(f"CYCLE: {word} needs a value", path, line)
            v = _number(rest[i + 1][0], path, line, "CYCLE")
            if word in ("MMPM", "IPM", "MMPR", "IPR"):
                feed_word, feed_val = word, v
            else:
                vals[{"INCR": "STEP", "RAPTO": "CLEAR"}.get(word, word)] = v
            i += 2
        elif _NUM.match(tok):
            positional.append(_number(tok, path, line, "CYCLE"))
            i += 1
        else:
            raise ToolpathError(f"CYCLE: unknown word {tok!r}", path, line)
    names = [n for n in ("DEPTH", "CLEAR") if n not in vals]
    if len(positional) > len(names):
        raise ToolpathError(
            f"CYCLE: {len(positional)} unnamed values; cannot tell which is depth and clearance "
            "(use DEPTH,d ... CLEAR,c)",
            path,
            line,
        )
    for n, v in zip(names, positional):
        vals[n] = v
    if "DEPTH" not in vals:
        raise ToolpathError("CYCLE: no depth", path, line)
    if feed_val is not None:
        feed = _feed_value(feed_val, feed_word, scale, rpm, path, line, "CYCLE")
    elif math.isfinite(modal_feed):
        feed = modal_feed
    else:
        raise ToolpathError("CYCLE: no feed (neither in the CYCLE nor an earlier FEDRAT)", path, line)
    depth = vals["DEPTH"] * scale
    clear = vals.get("CLEAR", 0.0) * scale
    step = vals.get("STEP", 0.0) * scale
    if depth <= 0 or clear < 0:
        raise ToolpathError(f"CYCLE: depth must be > 0 and clearance >= 0, got {depth:g} and {clear:g} mm", path, line)
    if kind in ("deep", "chip") and step <= 0:
        raise ToolpathError(f"CYCLE/{up[0]}: pecking needs STEP,s > 0", path, line)
    return {
        "kind": kind,
        "depth": depth,
        "clear": clear,
        "step": step,
        "feed": feed / 1000.0,
        "rapid_out": rapid_out,
        "line": line,
    }


def _hole(out: PathBuilder, cyc: dict, line: int, p, u, pos, op, path) -> None:
    """Expand one cycle point into approach, feed(s) to depth and retract."""
    un = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
    if abs(un - 1.0) > 1e-3:
        raise ToolpathError(f"tool axis is not a unit vector: |u| = {un:.6g}", path, line)
    ux, uy, uz = u[0] / un, u[1] / un, u[2] / un

    def at(d):  # point at distance d above the cycle point along the axis
        return (p[0] + d * ux, p[1] + d * uy, p[2] + d * uz)

    clear, depth, f = cyc["clear"], cyc["depth"], cyc["feed"]
    top = at(clear)
    if pos is None or max(abs(top[0] - pos[0]), abs(top[1] - pos[1]), abs(top[2] - pos[2])) > 1e-9:
        out.move(line, top, u, math.nan, True, op)
    if cyc["kind"] == "drill":
        out.move(line, at(-depth), u, f, False, op)
    else:
        done = 0.0
        while done < depth - 1e-9:
            nxt = min(done + cyc["step"], depth)
            if cyc["kind"] == "deep" and done > 0:
                out.move(line, at(-done), u, math.nan, True, op)  # rapid back down to the previous depth
            out.move(line, at(-nxt), u, f, False, op)
            done = nxt
            if cyc["kind"] == "deep" and done < depth - 1e-9:
                out.move(line, top, u, math.nan, True, op)  # chip clearing retract
    if cyc["rapid_out"]:
        out.move(line, top, u, math.nan, True, op)
    else:
        out.move(line, top, u, f, False, op, exempt=True)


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
    rapid blocks (``motion == "rapid"``; without a motion column, blocks with
    a null feed), ``TOOL PATH/name`` and ``END-OF-PATH`` around operations and
    one six-value ``GOTO`` per block."""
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
    feed = (
        df["feed"].cast(pl.Float64).fill_null(float("nan")).to_numpy()
        if "feed" in df.columns
        else np.full(len(x), np.nan)
    )
    rapid = (df["motion"] == "rapid").fill_null(False).to_numpy() if "motion" in df.columns else np.isnan(feed)
    ops = df["operation"].to_list() if "operation" in df.columns else [None] * len(x)
    last_feed = None
    cur_op = None
    for r in range(len(x)):
        if ops[r] != cur_op:
            if cur_op is not None:
                out.append("END-OF-PATH")
            if ops[r] is not None:
                out.append(f"TOOL PATH/{ops[r]}")
            cur_op = ops[r]
        f = feed[r]
        if rapid[r]:
            out.append("RAPID")
        elif not math.isnan(f):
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
    if cur_op is not None:
        out.append("END-OF-PATH")
    out.append("FINI")
    path.write_text("\n".join(out) + "\n", encoding="utf-8")


def _fmt(v: float, decimals: int) -> str:
    s = f"{float(v):.{decimals}f}"
    if s.startswith("-") and float(s) == 0.0:
        s = s[1:]  # no "-0.000"
    return s
