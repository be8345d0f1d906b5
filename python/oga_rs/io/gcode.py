"""ISO G-code (LinuxCNC / Fanuc / Sinumerik ISO) for a tilting-rotary table:
A/C (the Mikron UCP 710, ``kinematics.kind = "table_ac"``, the default) or
B/C (a trunnion, ``"table_bc"``).

The machine's tilt axis (``tilt_axis``: "A" or "B"; by default the one of the
machine given as ``travel``, else "A") decides which rotary word a program may
use: on an A/C machine a B word is refused naming the line, on a B/C machine
an A word is (a program posted for the other kind of machine).

Two forms of 5-axis blocks are read:

Joint form ``G1 X.. Y.. Z.. A.. C.. F..`` (``B..`` for ``A..`` on a B/C machine)
    X, Y, Z, A (or B), C are machine axis values (A, B, C in degrees). The tool
    axis in the workpiece frame follows from the rotary axes alone,
    u_w = (sin A sin C, sin A cos C, cos A) on A/C (ARCHITECTURE.md),
    u_w = (-sin B cos C, sin B sin C, cos B) on B/C
    (``rust/src/kinematics/table_bc.rs``). Only while the rotary axes stay at
    zero are the programmed X, Y, Z the tool tip C_L in the workpiece frame;
    once one leaves zero, C_L needs the machine's kinematics (pivot,
    workpiece origin, tool length). So :func:`read_toolpath` reads such a
    program through the FKT of the machine given as ``travel`` (x, y, z, i,
    j, k; the programmed joints kept as ``A, C`` or ``B, C`` columns, which
    the planner follows, winding included) and, without a machine, refuses it
    naming the first line off zero: read as C_L it would move the tool
    elsewhere. :func:`read_gcode_joints` gives the axis values themselves.
    The programmed F is kept as the row feed (the feed along the path, as
    :func:`oga_rs.kinematics.toolpath_from_joints` does).
Tool-vector form (Siemens 840D, ``TRAORI``) ``G1 X.. Y.. Z.. A3=.. B3=.. C3=.. F..``
    X, Y, Z are C_L in the workpiece frame and (A3, B3, C3) the tool axis
    direction (normalised on reading); the same on either kind of machine
    (the planner's IKT turns it into A/C or B/C). As on the Siemens control, when a
    block programs any of A3/B3/C3 the components it leaves out are zero;
    a block without any keeps the previous orientation.

Motion: G0 (rapid: ``motion = "rapid"``, feed null), G1, G2/G3 arcs and
helices in G17 (XY, about +Z), G18 (ZX, about +Y), G19 (YZ, about +X): G3
counterclockwise, G2 clockwise about that axis (looking from its positive
end), the axis word of the third direction moving linearly (helix). Centre
by I/J/K — incremental from the start point (G91.1, the LinuxCNC/Fanuc
default) or absolute (G90.1); the offset along the plane normal must be 0 —
or by R (R > 0: the arc of at most 180°, R < 0: the longer one; a full
circle needs I/J/K). ``P n`` on an arc: n turns (LinuxCNC). End point and
centre must agree within the radius tolerance (else refused). Arcs are
sampled within the chordal tolerance (see :mod:`oga_rs.io._path`). G90
absolute and G91 incremental positions.

Feeds: F in mm/min (G21 / G71 / G710) or in/min (G20 / G70 / G700),
converted to m/min; G94 units per minute (default); G95 per revolution
(F × the last S, refused without S); G93 inverse time: F is 1/minutes for
the block, so the row gets the equivalent feed L·F (L: the block's XYZ path
length, mm — for the joint form the machine X, Y, Z length), every G1/G2/G3
block needs its own F; a block that moves only rotary axes under G93 has no
linear feed: its feed is null (the planner's default applies) and one
collected warning names those lines.

Start: axes not programmed before the first move are taken from the first
block that programs them (a warning says so), unless ``start=(x, y, z)`` is
given. Harmless words are ignored: G17–G19, G40, G43 (H), G43.4, G49, G54–G59
(also .1), G61, G61.1, G64 (P, Q), G80, G90, G94, G98, G99, G500, G60x, G64x,
M, S, T, H, D, N, O program numbers, comments in ``( )`` and after ``;``,
block delete ``/``, ``%`` framing (text outside the ``%`` lines is skipped),
a UTF-8 byte-order mark, program end (M2/M30: later lines are skipped), G4
dwell blocks, Siemens ``T="name"``, ``MSG("...")`` and the keywords TRAORI,
TRAFOOF, ORIWKS, ORIMKS, ORIAXES, ORIVECT, SOFT, BRISK, FFWON, FFWOF,
COMPON, COMPCURV, COMPCAD, COMPOF, UPATH, SPATH, STOPRE, CFC, CFTCP, CFIN,
DIAMOF, WORKPIECE(...), CYCLE832(...). Everything else is refused naming
the line: Heidenhain conversational programs, Sinumerik variables and
parameters (``DEF``, ``R1=``, ``_VAR=``, ``X=_VAR``), frames (TRANS,
ATRANS, ROT, AROT, SCALE, ASCALE, MIRROR, AMIRROR, CYCLE800, ...), TRAORI
orientation by angles (A2=, LEAD=, TILT=, ORIEULER, ...), LinuxCNC
parameters and expressions (``#1``, ``[...]``, o-codes), canned cycles
G81–G89, cutter compensation G41/G42, G28/G30/G53/G92/G10/G52/G68/G51,
splines G5, unknown G codes, keywords and addresses (U, V, W, and the
rotary word of the other machine kind).
Mixing joint rotary words with A3/B3/C3 in one file is an error.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import polars as pl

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

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)"
_TOKEN = re.compile(
    rf"""\s*(?:
      (?P<vec>[ABC]3)\s*=\s*(?P<vnum>{_NUMBER})       # Siemens tool vector A3=..
    | (?P<kw>[A-Z_]{{3,}}[A-Z0-9_]*)(?P<call>\(.*?\))?   # control keyword TRAORI, CYCLE832(..)
    | (?P<addr>[A-Z])\s*=?\s*(?P<num>{_NUMBER})        # address word X10.5, X=10.5
    )""",
    re.VERBOSE,
)

_HARMLESS_KEYWORDS = frozenset(
    """TRAORI TRAFOOF ORIWKS ORIMKS ORIAXES ORIVECT SOFT BRISK FFWON FFWOF COMPON COMPCURV COMPCAD
    COMPOF UPATH SPATH STOPRE CFC CFTCP CFIN DIAMOF WORKPIECE CYCLE832 MSG""".split()
)
_FRAME_KEYWORDS = frozenset(
    "TRANS ATRANS ROT AROT ROTS AROTS SCALE ASCALE MIRROR AMIRROR CYCLE800 CRPL G58 G59 TOFRAME TOROT PAROT".split()
)
_ORIENTATION_KEYWORDS = frozenset(
    "ORIEULER ORIRPY ORIRPY2 ORIVIRT1 ORIVIRT2 ORIPLANE ORICONCW ORICONCCW ORICONIO".split()
)
_FLOW_KEYWORDS = frozenset(
    "DEF IF ELSE ENDIF WHILE ENDWHILE FOR ENDFOR LOOP ENDLOOP REPEAT GOTOF GOTOB GOTO LABEL CASE MCALL PROC".split()
)

# G codes that change nothing this reader models.
_G_IGNORED = {
    17,
    18,
    19,
    40,
    43,
    49,
    54,
    55,
    56,
    57,
    58,
    59,
    60,
    61,
    64,
    80,
    94,
    98,
    99,
    500,
    601,
    602,
    641,
    642,
    643,
    644,
    645,
}
_G_DECIMAL_IGNORED = {43.4, 61.1, 64.0, 54.1, 59.1, 59.2, 59.3}
_G_REFUSED = {
    5: "spline G5",
    7: "lathe diameter mode G7",
    8: "lathe radius mode G8",
    10: "offset setting G10",
    15: "polar coordinates off G15",
    16: "polar coordinates G16",
    28: "reference return G28",
    30: "reference return G30",
    33: "spindle-synchronised motion G33",
    38: "probing G38",
    41: "cutter radius compensation G41 (the control would offset the path)",
    42: "cutter radius compensation G42 (the control would offset the path)",
    50: "scaling G50",
    51: "scaling G51",
    52: "local coordinate offset G52",
    53: "machine coordinates G53",
    68: "coordinate rotation G68",
    69: "coordinate rotation G69",
    92: "coordinate offset G92",
}
_IGNORED_ADDR = set("NMSTHDOQLE")
_PLANES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}  # first, second, normal axis index


class _Refused(Exception):
    pass


def _strip_comments(raw: str, path, line: int) -> str:
    """The block without its comments: ``( ... )`` (not nested in RS274/NGC,
    counted here so that a stray parenthesis is named) and everything after a
    ``;`` that is outside parentheses (a ``;`` inside ``( )`` is comment text)."""
    if "(" not in raw and ")" not in raw:
        return raw.split(";", 1)[0].strip()
    out = []
    depth = 0
    for ch in raw:
        if ch == "(":
            depth += 1
        elif ch == ")":
            if depth == 0:
                raise ToolpathError("unbalanced ')'", path, line)
            depth -= 1
        elif depth == 0:
            if ch == ";":
                break
            out.append(ch)
    if depth:
        raise ToolpathError("unclosed '(' comment", path, line)
    return "".join(out).strip()


_HEIDENHAIN = re.compile(
    r"^\s*\d+\s+(BEGIN\s+PGM|END\s+PGM|TOOL\s+CALL|BLK\s+FORM|CYCL\s+DEF|L\s+[XYZIJKABC][+-]|CC\s+X|LBL\s)", re.I
)
_SIEMENS_STRING = re.compile(r'(\bT\s*=\s*"[^"]*")|(\bMSG\s*\(\s*"[^"]*"\s*\))', re.I)
_SIEMENS_VARIABLE = re.compile(r"(^|\s)(DEF\s|R\d+\s*=|_[A-Z0-9_]*\s*=|\$[A-Z])|\b[A-Z][A-Z0-9]*\s*=\s*[A-Z_(]", re.I)
_ORIENT_WORD = re.compile(r"\b(A2|B2|C2|A4|B4|C4|A5|B5|C5|LEAD|TILT|THETA)\s*=", re.I)
_LINUXCNC_O = re.compile(
    r"^O\s*(\d+|<[^>]*>)\s*(SUB|ENDSUB|CALL|IF|ELSE|ELSEIF|ENDIF|DO|WHILE|ENDWHILE|REPEAT|ENDREPEAT|RETURN|BREAK|CONTINUE)\b",
    re.I,
)


def _program_lines(text: str):
    """(line number, raw text) of the program proper: inside the % frame
    when there is one, up to M2/M30 (checked by the caller)."""
    lines = text.splitlines()
    pct = [i for i, ln in enumerate(lines) if ln.lstrip().startswith("%")]
    first_nonblank = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    lo, hi = 0, len(lines)
    if len(pct) >= 2:
        lo, hi = pct[0] + 1, pct[1]
    elif len(pct) == 1:
        if pct[0] == first_nonblank:
            lo = pct[0] + 1
        else:
            hi = pct[0]
    return [(i + 1, lines[i]) for i in range(lo, hi)], sum(
        1 for i in range(0, len(lines)) if (i < lo - 1 or i > hi) and lines[i].strip()
    )


def tilt_axis_of(travel, tilt_axis: str | None) -> str:
    """The tilt axis a reader accepts: ``tilt_axis`` if given, else the one of
    the machine passed as ``travel`` (a :class:`oga_rs.Machine`), else "A"."""
    if tilt_axis is None:
        tilt_axis = getattr(travel, "tilt_axis", "A")
    if tilt_axis not in ("A", "B"):
        raise ValueError(f'tilt_axis must be "A" or "B", got {tilt_axis!r}')
    return tilt_axis


def _joint_axis(rot: np.ndarray, tilt_axis: str) -> np.ndarray:
    """Workpiece tool axis of (tilt, C) rows in degrees (the kind's u_w)."""
    t = np.radians(rot[:, 0])
    c = np.radians(rot[:, 1])
    if tilt_axis == "A":
        return np.column_stack([np.sin(t) * np.sin(c), np.sin(t) * np.cos(c), np.cos(t)])
    return np.column_stack([-np.sin(t) * np.cos(c), np.sin(t) * np.sin(c), np.cos(t)])


def _parse(path, chord_tolerance: float = CHORD_TOLERANCE, start=None, tilt_axis: str = "A"):
    """(PathBuilder with the moves, orientation form 'joint' | 'vector' | 'none')."""
    other_tilt = "B" if tilt_axis == "A" else "A"
    text = Path(path).read_text(encoding="utf-8-sig", errors="replace")
    out = PathBuilder(path, chord_tolerance)
    prog, outside = _program_lines(text)
    for line, raw in prog[:40]:
        if _HEIDENHAIN.match(raw):
            raise ToolpathError(
                "Heidenhain conversational (Klartext) program: not supported; post the part as ISO G-code or APT/CL",
                path,
                line,
            )
    if start is not None:
        if len(start) != 3 or not all(math.isfinite(float(v)) for v in start):
            raise ValueError(f"start must be three finite coordinates (mm), got {start!r}")
        pos: list[float] = [float(v) for v in start]
    else:
        pos = [math.nan, math.nan, math.nan]
    first_seen: list[int | None] = [None, None, None] if start is None else [0, 0, 0]
    backfilled = False
    rot = [0.0, 0.0]  # tilt (A or B), C (deg)
    vec = (0.0, 0.0, 1.0)
    feed_word: float = math.nan  # last F, in the file's units
    feed_units_scale = 1.0
    spindle: float | None = None
    feed_mode = 94
    scale = 1.0
    motion: int | None = None
    plane = 17
    absolute = True
    arc_absolute = False
    form_joint_line = form_vector_line = None
    motion_scale: float | None = None
    units_line: int | None = None
    rotary_only_g93: list[int] = []
    ended_at: int | None = None
    after_end = 0

    for line, raw in prog:
        body = _strip_comments(raw, path, line).upper()
        rot_before = (rot[0], rot[1])
        if body.startswith("/"):
            body = body[1:].strip()
        if not body:
            continue
        if ended_at is not None:
            after_end += 1
            continue
        if '"' in body:
            body = _SIEMENS_STRING.sub(" ", body)
            if '"' in body:
                raise ToolpathError(
                    f'quoted text {body[:30]!r}: only T="name" and MSG("...") are understood', path, line
                )
        if "#" in body or "[" in body:
            raise ToolpathError(
                "LinuxCNC/Fanuc parameters or expressions (#, [...]) are not evaluated; post the program with numbers",
                path,
                line,
            )
        if body[0] == "O" and _LINUXCNC_O.match(body):
            raise ToolpathError("LinuxCNC o-code (subroutine or flow control) is not evaluated", path, line)
        has_eq = "=" in body
        if (has_eq or "DEF" in body or "$" in body) and _SIEMENS_VARIABLE.search(body):
            raise ToolpathError(
                "Sinumerik variables/parameters (DEF, R-parameters, _VAR=, X=_VAR, $ system variables) are not "
                "evaluated; post the program with numbers",
                path,
                line,
            )
        if has_eq and _ORIENT_WORD.search(body):
            raise ToolpathError(
                "TRAORI orientation by angles (A2=/B2=/C2=, LEAD=, TILT=) is not interpreted; post the tool axis as "
                f"A3=/B3=/C3= vectors or as joint {tilt_axis}/C words",
                path,
                line,
            )
        words: list[tuple[str, float]] = []
        vwords: dict[str, float] = {}
        at = 0
        while at < len(body):
            m = _TOKEN.match(body, at)
            if not m or m.end() == at:
                rest = body[at:].strip()
                if not rest:
                    break
                raise ToolpathError(f"cannot parse {rest[:20]!r} (malformed number or word)", path, line)
            at = m.end()
            if m.group("vec") or m.group("addr"):
                text = m.group("vnum") if m.group("vec") else m.group("num")
                value = float(text)
                if not abs(value) <= MAX_ABS_NUMBER:  # also catches a digit string too long for a float (inf)
                    raise ToolpathError(f"number {text!r} is out of range (|value| > {MAX_ABS_NUMBER:g})", path, line)
                if m.group("vec"):
                    vwords[m.group("vec")] = value
                else:
                    words.append((m.group("addr"), value))
            else:
                kw = m.group("kw")
                if kw in _HARMLESS_KEYWORDS:
                    continue
                if kw in _FRAME_KEYWORDS:
                    raise ToolpathError(
                        f"Sinumerik frame {kw} changes the coordinate system: not supported; post the program "
                        "without frames (positions in the part frame)",
                        path,
                        line,
                    )
                if kw in _ORIENTATION_KEYWORDS:
                    raise ToolpathError(
                        f"TRAORI orientation mode {kw} is not interpreted; post A3=/B3=/C3= tool vectors", path, line
                    )
                if kw in _FLOW_KEYWORDS:
                    raise ToolpathError(f"Sinumerik program flow / definition {kw} is not evaluated", path, line)
                if kw.startswith("CYCLE") or kw.startswith("POCKET") or kw.startswith("SLOT") or kw.startswith("HOLES"):
                    raise ToolpathError(
                        f"Sinumerik cycle {kw} moves the tool and is not expanded; let the post-processor write the "
                        "moves",
                        path,
                        line,
                    )
                raise ToolpathError(f"unknown control keyword {kw}: not interpreted (it may move the tool)", path, line)
        gs = [v for a, v in words if a == "G"]
        if any(g == 4 for g in gs):
            continue  # dwell: its X/F/P words are dwell times
        new_scale = None
        for g in gs:
            if g != int(g):
                if round(g, 1) == 90.1:
                    arc_absolute = True
                elif round(g, 1) == 91.1:
                    arc_absolute = False
                elif round(g, 1) in _G_DECIMAL_IGNORED:
                    pass
                else:
                    raise ToolpathError(f"unsupported G{g:g}", path, line)
                continue
            g = int(g)
            if g in (0, 1, 2, 3):
                motion = g
            elif g in (17, 18, 19):
                plane = g
            elif g in (20, 70, 700):
                new_scale = MM_PER_INCH
            elif g in (21, 71, 710):
                new_scale = 1.0
            elif g == 90:
                absolute = True
            elif g == 91:
                absolute = False
            elif g in (93, 94, 95):
                feed_mode = g
                if g == 93:
                    feed_word = math.nan  # inverse time: every block carries its own F
            elif 73 <= g <= 89 and g != 80:
                raise ToolpathError(
                    f"canned cycle G{g} is not expanded; let the post-processor write the moves (G0/G1)", path, line
                )
            elif g in _G_REFUSED:
                raise ToolpathError(f"{_G_REFUSED[g]} is not supported", path, line)
            elif g not in _G_IGNORED:
                raise ToolpathError(f"unsupported G{g}", path, line)
        if new_scale is not None:
            if new_scale != scale:
                units_line = line
            scale = new_scale
        target = list(pos)
        seen_lin = [False, False, False]
        seen_rot = False
        ijk: dict[str, float] = {}
        radius = None
        turns = None
        block_f = None
        for a, v in words:
            if a in "XYZ":
                idx = "XYZ".index(a)
                if absolute:
                    target[idx] = v * scale
                else:
                    if math.isnan(pos[idx]):
                        raise ToolpathError(f"incremental {a} (G91) from an unknown position", path, line)
                    target[idx] = target[idx] + v * scale
                seen_lin[idx] = True
            elif a == tilt_axis:
                rot[0] = v if absolute else rot[0] + v
                seen_rot = True
            elif a == "C":
                rot[1] = v if absolute else rot[1] + v
                seen_rot = True
            elif a == other_tilt:
                kind = "table_bc" if other_tilt == "B" else "table_ac"
                raise ToolpathError(
                    f"{a} axis word: the machine has the rotary axes {tilt_axis} and C (a program for a "
                    f'{other_tilt}/C machine: read it with a kinematics.kind = "{kind}" machine; '
                    "B3= is the Siemens tool vector)",
                    path,
                    line,
                )
            elif a == "F":
                if v <= 0:
                    raise ToolpathError(f"feed must be positive, got F{v:g}", path, line)
                block_f = v
            elif a == "S":
                spindle = abs(v) if v != 0 else None
            elif a in "IJK":
                ijk[a] = v * scale
            elif a == "R":
                radius = v * scale
            elif a == "P":
                turns = v
            elif a == "G" or a in _IGNORED_ADDR:
                pass
            else:
                raise ToolpathError(f"unsupported address {a}", path, line)
        if block_f is not None:
            feed_word = block_f
            feed_units_scale = scale
        if seen_rot:
            form_joint_line = form_joint_line or line
        if vwords:
            form_vector_line = form_vector_line or line
            new_vec = (vwords.get("A3", 0.0), vwords.get("B3", 0.0), vwords.get("C3", 0.0))
        else:
            new_vec = vec
        if form_joint_line and form_vector_line:
            raise ToolpathError(
                f"joint {tilt_axis}/C words (line {form_joint_line}) mixed with tool-vector A3/B3/C3 words "
                f"(line {form_vector_line})",
                path,
                line,
            )
        is_arc = motion in (2, 3) and (ijk or radius is not None or any(seen_lin))
        if (ijk or radius is not None) and motion not in (2, 3):
            what = "arc centre I/J/K" if ijk else "radius R"
            raise ToolpathError(f"{what} outside G2/G3 (I/J/K tool vectors are not read; use A3/B3/C3)", path, line)
        if turns is not None and not is_arc:
            turns = None  # P of other words (G64 P.. is handled above as ignored)
        ends = any(a == "M" and v in (2, 30) for a, v in words)
        if is_arc and not any(seen_lin) and radius is not None:
            fa, sa, _ = _PLANES[plane]
            raise ToolpathError(
                f"radius-format arc (R) without end point words {'XYZ'[fa]}/{'XYZ'[sa]} (G{plane}): "
                "a full circle needs the centre form I/J/K",
                path,
                line,
            )
        # An arc block with centre words but no end point words is a full circle
        # about that centre (RS274/NGC; LinuxCNC's interpreter agrees).
        if not (any(seen_lin) or seen_rot or vwords or is_arc):
            if ends:
                ended_at = line
            continue
        if motion is None:
            raise ToolpathError("motion word with no motion mode (G0/G1/G2/G3) active", path, line)
        if motion_scale is None:
            motion_scale = scale
        elif scale != motion_scale:
            raise ToolpathError(
                "unit mismatch: motion in other units than the earlier blocks (G20/G21 change)", path, units_line
            )
        for idx in range(3):
            if seen_lin[idx] and first_seen[idx] is None:
                first_seen[idx] = line
        rapid = motion == 0
        # feed of this block, mm/min (NaN = not programmed); G93 needs the block length first
        if rapid:
            feed_mm = math.nan
        elif feed_mode == 93:
            if block_f is None:
                raise ToolpathError("inverse-time feed (G93): this block has no F word", path, line)
            feed_mm = math.nan  # set below from the length
        elif feed_mode == 95:
            if math.isnan(feed_word):
                feed_mm = math.nan
            else:
                if spindle is None:
                    raise ToolpathError(
                        "per-revolution feed (G95) needs the spindle speed S: none programmed", path, line
                    )
                feed_mm = feed_word * feed_units_scale * spindle
        else:
            feed_mm = feed_word * feed_units_scale
        rot_now = (rot[0], rot[1])
        if is_arc:
            if any(math.isnan(c) for c in pos):
                raise ToolpathError(
                    "arc from an unknown position: program X, Y and Z before the first G2/G3", path, line
                )
            fa, sa, na = _PLANES[plane]
            normal = [0.0, 0.0, 0.0]
            normal[na] = 1.0
            if motion == 2:
                normal[na] = -1.0
            letters = "IJK"
            if radius is not None:
                if ijk:
                    raise ToolpathError("arc with both R and I/J/K", path, line)
                centre = _centre_from_radius(pos, target, radius, normal, fa, sa, na, path, line)
                full = False
            else:
                if letters[na] in ijk and abs(ijk[letters[na]]) > 1e-12:
                    raise ToolpathError(
                        f"arc centre offset {letters[na]} along the plane normal (G{plane}); check the plane",
                        path,
                        line,
                    )
                if not (letters[fa] in ijk or letters[sa] in ijk):
                    raise ToolpathError(
                        f"arc without centre words {letters[fa]}/{letters[sa]} or R (G{plane})", path, line
                    )
                centre = list(pos)
                for ax in (fa, sa):
                    off = ijk.get(letters[ax], 0.0)
                    centre[ax] = off if arc_absolute else pos[ax] + off
                full = True
            extra = 0
            if turns is not None:
                if turns != int(turns) or turns < 1:
                    raise ToolpathError(f"arc turns P must be a whole number >= 1, got P{turns:g}", path, line)
                extra = int(turns) - 1
            out.arc(
                line,
                tuple(pos),
                tuple(target),
                tuple(centre),
                tuple(normal),
                vec,
                new_vec,
                feed_mm / 1000.0,
                None,
                extra_turns=extra,
                full_if_closed=full,
                rot0=rot_before,
                rot1=rot_now,
                what=f"G{motion} arc",
                # a G93 block without F was refused above
                inverse_time=block_f if feed_mode == 93 else None,
            )
        else:
            if feed_mode == 93 and not rapid and block_f is not None:  # a G93 block without F was refused above
                known = [i for i in range(3) if not (math.isnan(pos[i]) or math.isnan(target[i]))]
                length = math.sqrt(sum((target[i] - pos[i]) ** 2 for i in known))
                if length > 0:
                    feed_mm = length * block_f
                else:
                    rotary_only_g93.append(line)
            out.move(line, tuple(target), new_vec, feed_mm / 1000.0, rapid, None, rot_now)
        vec = new_vec
        pos = target
        if ends:
            ended_at = line

    form = "vector" if form_vector_line else ("joint" if form_joint_line else "none")
    if not len(out):
        raise ToolpathError("no motion blocks (G0/G1/G2/G3 with axis words)", path, None)
    xyz = out.points()
    missing = [a for a, f in zip("XYZ", first_seen) if f is None]
    if missing:
        raise ToolpathError(f"missing field: {', '.join(missing)} never programmed", path, out.lines[0])
    if np.isnan(xyz).any():
        for ax in range(3):
            col = xyz[:, ax]
            nan = np.isnan(col)
            if nan.any():
                col[nan] = col[int(np.argmax(~nan))]  # before the first value: that value
        out.set_points(xyz)
        backfilled = True
    if backfilled:
        warn(
            path,
            "the first moves do not program every axis: "
            + ", ".join(f"{a} taken from line {f}" for a, f in zip("XYZ", first_seen) if f and f > out.lines[0])
            + " (pass start=(x, y, z) to give the start position)",
        )
    if rotary_only_g93:
        shown = ", ".join(str(n) for n in rotary_only_g93[:5]) + (" ..." if len(rotary_only_g93) > 5 else "")
        warn(
            path,
            f"{len(rotary_only_g93)} inverse-time (G93) block(s) move only rotary axes (lines {shown}): "
            "no linear feed follows from them, their feed is null (the planner's default applies)",
        )
    if outside:
        warn(path, f"skipped {outside} line(s) outside the % frame")
    out.declared_inch = motion_scale == MM_PER_INCH
    if after_end:
        warn(path, f"skipped {after_end} line(s) after the program end (M2/M30, line {ended_at})")
    return out, form


def _centre_from_radius(p0, p1, radius, normal, fa, sa, na, path, line):
    """Centre of the arc of signed ``radius`` from p0 to p1 in the plane (fa, sa)."""
    dx, dy = p1[fa] - p0[fa], p1[sa] - p0[sa]
    d = math.hypot(dx, dy)
    if d < 1e-9:
        raise ToolpathError("R-form arc with end = start: a full circle needs I/J/K", path, line)
    half = d / 2.0
    r = abs(radius)
    tol = 5e-3 + 1e-5 * r
    if half > r + tol:
        raise ToolpathError(f"arc radius R{radius:g} is smaller than half the chord ({half:.6g} mm)", path, line)
    h = math.sqrt(max(r * r - half * half, 0.0))
    cx, cy = dx / d, dy / d
    # n x c in plane coordinates: the sign of the normal picks the side (G3: +, G2: -)
    s = normal[na]
    px, py = -s * cy, s * cx
    if radius < 0:
        px, py = -px, -py
    centre = list(p0)
    centre[fa] = p0[fa] + dx / 2.0 + h * px
    centre[sa] = p0[sa] + dy / 2.0 + h * py
    return centre


def read_gcode(
    path: str | os.PathLike[str],
    *,
    reversal_angle: float | None = REVERSAL_ANGLE_DEG,
    chord_tolerance: float = CHORD_TOLERANCE,
    start=None,
    travel=None,
    tilt_axis: str | None = None,
) -> pl.DataFrame:
    """Read ISO G-code into the toolpath table (see the module docstring).

    ``tilt_axis`` ("A" or "B"): the rotary word joint blocks use besides C;
    default: the one of the machine given as ``travel``, else "A"."""
    tilt = tilt_axis_of(travel, tilt_axis)
    out, form = _parse(path, chord_tolerance, start, tilt)
    lines, xyz, ijk, rot, feed, rapid, exempt, ops = out.arrays()
    check_extent(path, xyz, lines, out.declared_inch, travel)
    joints = None
    if form == "joint":
        ijk = _joint_axis(rot, tilt)
        turned = np.flatnonzero((rot[:, 0] != 0) | (rot[:, 1] != 0))
        if len(turned):
            xyz, ijk = _workpiece_cl(path, xyz, rot, tilt, travel, int(lines[turned[0]]))
            # the programmed joints: the planner follows them (and C's winding)
            joints = pl.DataFrame({tilt: rot[:, 0], "C": rot[:, 1]}, schema={tilt: pl.Float64, "C": pl.Float64})
    return finish(
        path, lines, xyz, ijk, feed, rapid, joints, reversal_angle=reversal_angle, operation=ops, exempt=exempt
    )


def _workpiece_cl(path, xyz: np.ndarray, rot: np.ndarray, tilt: str, machine, line: int):
    """(C_L, u) in the workpiece frame of joint blocks (machine X, Y, Z and
    the rotary axes), by the machine's forward kinematics (its pivot,
    workpiece origin and tool length). Once a rotary axis is off zero the
    programmed X, Y, Z are not C_L, so without a machine the program is
    refused naming the first such line: read as C_L they would move the tool
    elsewhere."""
    from ..kinematics import fkt

    if not hasattr(machine, "kinematics_kind"):
        raise ToolpathError(
            f"joint-form G-code with {tilt}/C off zero: X, Y, Z are machine axes, not the tool tip in the "
            "workpiece frame; pass the machine (travel=oga_rs.Machine...) to read them through its "
            "kinematics, or read the axis values with read_gcode_joints",
            path,
            line,
        )
    if machine.tilt_axis != tilt:
        raise ToolpathError(
            f"the program's tilt axis is {tilt} but the machine {machine.name!r} has {machine.tilt_axis}", path, line
        )
    p = fkt(machine, np.column_stack([xyz, rot]))
    return np.ascontiguousarray(p[:, :3]), np.ascontiguousarray(p[:, 3:])


def read_gcode_joints(
    path: str | os.PathLike[str],
    *,
    chord_tolerance: float = CHORD_TOLERANCE,
    start=None,
    tilt_axis: str | None = None,
    machine=None,
) -> pl.DataFrame:
    """Joint-space G-code as machine axis values.

    Columns ``block, line, X, Y, Z`` (mm), ``A, C`` (``B, C`` on a B/C
    machine; deg), ``feed`` (m/min, null on G0 and before the first F) and
    ``motion`` ("feed" | "rapid").
    Arcs are sampled as in :func:`read_toolpath` (``chord_tolerance``, mm).
    A 3-axis program gives A = C = 0; a tool-vector program (A3/B3/C3) has
    no joint values and is refused. Duplicate consecutive blocks are kept
    (no validation beyond parsing).

    Parameters
    ----------
    path : path-like
        The G-code file.
    chord_tolerance : float
        Chordal tolerance for sampling arcs into rows, mm.
    start : (x, y, z), optional
        The position before the first block, mm (programs whose first moves
        leave axes out).
    tilt_axis : {"A", "B"}, optional
        The machine's tilt axis; default: the one of ``machine``, else "A".
    machine : Machine, optional
        The machine the program is for (its tilt axis).

    Returns
    -------
    polars.DataFrame
        ``block, line, X, Y, Z`` (mm), ``A, C`` or ``B, C`` (deg), ``feed``
        (m/min), ``motion``.
    """
    tilt = tilt_axis_of(machine, tilt_axis)
    out, form = _parse(path, chord_tolerance, start, tilt)
    if form == "vector":
        raise ToolpathError("tool-vector program (A3/B3/C3): no joint values; use read_toolpath", path, out.lines[0])
    lines, xyz, _ijk, rot, feed, rapid, _exempt, _ops = out.arrays()
    feed = np.where(rapid, np.nan, feed)
    return pl.DataFrame(
        {
            "block": pl.Series(np.arange(len(lines), dtype=np.int64)),
            "line": pl.Series(lines, dtype=pl.Int64),
            "X": xyz[:, 0],
            "Y": xyz[:, 1],
            "Z": xyz[:, 2],
            tilt: rot[:, 0],
            "C": rot[:, 1],
            "feed": pl.Series(feed, dtype=pl.Float64, nan_to_null=True),
            "motion": pl.select(
                pl.when(pl.Series(rapid, dtype=pl.Boolean)).then(pl.lit("rapid")).otherwise(pl.lit("feed"))
            )
            .to_series()
            .alias("motion"),
        },
        schema_overrides={c: pl.Float64 for c in ("X", "Y", "Z", tilt, "C")},
    )


def write_gcode(df: pl.DataFrame, path: Path, *, decimals: int = 6, comments: list[str] | None = None) -> None:
    """Siemens 840D tool-vector form: ``N.. G0|G1 X Y Z A3= B3= C3= F`` (G0 for
    ``motion == "rapid"``; without a motion column, for a null feed) with
    modal words left out when their printed value does not change (all three
    vector components are written whenever one changes)."""
    vd = decimals + 3
    out: list[str] = [f"; {ln}".rstrip() for c in (comments or []) for ln in (str(c).splitlines() or [""])]
    out += ["G90 G21 G94 G17", "TRAORI", "ORIWKS"]
    x, y, z, i, j, k = (df[c].to_numpy().astype(float) for c in "xyzijk")
    feed = (
        df["feed"].cast(pl.Float64).fill_null(float("nan")).to_numpy()
        if "feed" in df.columns
        else np.full(len(x), np.nan)
    )
    rapid = (df["motion"] == "rapid").fill_null(False).to_numpy() if "motion" in df.columns else np.isnan(feed)
    # the last printed value of each modal word (V: the tool vector's three components)
    prev: dict[str, str | tuple[str, str, str] | None] = dict.fromkeys(("G", "X", "Y", "Z", "V", "F"))
    n = 0
    for r in range(len(x)):
        words = []
        g = "G0" if rapid[r] else "G1"
        if g != prev["G"]:
            words.append(g)
            prev["G"] = g
        for name, val in (("X", x[r]), ("Y", y[r]), ("Z", z[r])):
            t = _fmt(val, decimals)
            if t != prev[name]:
                words.append(f"{name}{t}")
                prev[name] = t
        v = (_fmt(i[r], vd), _fmt(j[r], vd), _fmt(k[r], vd))
        if v != prev["V"]:
            words.append(f"A3={v[0]} B3={v[1]} C3={v[2]}")
            prev["V"] = v
        if g == "G1" and not math.isnan(feed[r]):
            t = _fmt(feed[r] * 1000.0, 4).rstrip("0").rstrip(".")
            if t != prev["F"]:
                words.append(f"F{t}")
                prev["F"] = t
        if not any(w[0] in "XYZ" or w.startswith("A3=") for w in words):
            # nothing moved in print precision: still emit a motion word so blocks stay 1:1
            words.append(f"X{prev['X']}")
        n += 10
        out.append(f"N{n} " + " ".join(words))
    out += ["TRAFOOF", "M30"]
    path.write_text("\n".join(out) + "\n", encoding="utf-8")


def _fmt(v: float, decimals: int) -> str:
    s = f"{float(v):.{decimals}f}"
    if s.startswith("-") and float(s) == 0.0:
        s = s[1:]
    return s
