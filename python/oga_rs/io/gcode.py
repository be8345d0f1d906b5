"""ISO G-code for the Mikron UCP 710 (A/C tilting-rotary table).

Two forms of 5-axis blocks are read:

Joint form ``G1 X.. Y.. Z.. A.. C.. F..``
    X, Y, Z, A, C are machine axis values (A, C in degrees). The tool axis in
    the workpiece frame follows from the rotary axes alone,
    u_w = (sin A sin C, sin A cos C, cos A) (ARCHITECTURE.md). **The x, y, z
    columns hold the programmed X, Y, Z as given**: turning them into the tool
    tip C_L in the workpiece frame needs the machine's kinematics (pivot,
    workpiece origin, tool length), so only for A = C = 0 (or a program
    written with the CNC's RTCP / TRAORI on) are they C_L. Use
    :func:`read_gcode_joints` and the machine kinematics for the full
    conversion; :func:`read_toolpath` warns when A or C is not zero.
Tool-vector form (Siemens 840D, ``TRAORI``) ``G1 X.. Y.. Z.. A3=.. B3=.. C3=.. F..``
    X, Y, Z are C_L in the workpiece frame and (A3, B3, C3) the tool axis
    direction (normalised on reading). As on the Siemens control, when a
    block programs any of A3/B3/C3 the components it leaves out are zero;
    a block without any keeps the previous orientation.

Common rules: axis words and F are modal; X/Y/Z must be programmed before
the first motion block that needs them; A and C start at 0, the tool vector
at (0, 0, 1). G0 (rapid, feed null) and G1 are the motion modes; a motion
word needs one of them active. F is in mm/min (G21 / G71 / G710) or in/min
(G20 / G70 / G700) and is converted to m/min; a motion block in other units
than the earlier ones is an error reported at the G20/G21 line (a final unit
reset with no motion after it is fine). G90 absolute only; G91, G2/G3
arcs, G93 inverse-time and G95 per-revolution feeds are refused. ``( )`` and
``;`` comments, ``N`` numbers, ``%`` and ``O`` program lines, ``/`` block
skip, M/S/T/H/D words and multi-letter control keywords (``TRAORI``,
``SOFT``, ``CYCLE832(...)``, ...) are ignored. G4 dwell blocks are skipped.
Mixing joint A/C words with A3/B3/C3 in one file is an error.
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

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)"
_TOKEN = re.compile(
    rf"""\s*(?:
      (?P<vec>[ABC]3)\s*=\s*(?P<vnum>{_NUMBER})       # Siemens tool vector A3=..
    | (?P<kw>[A-Z_]{{3,}}[A-Z0-9_]*)(?P<call>\(.*?\))?   # control keyword TRAORI, CYCLE832(..)
    | (?P<addr>[A-Z])\s*=?\s*(?P<num>{_NUMBER})        # address word X10.5, X=10.5
    )""",
    re.VERBOSE,
)

# G codes that change nothing this reader models.
_G_IGNORED = {17, 18, 19, 40, 49, 54, 55, 56, 57, 58, 59, 60, 61, 64, 80, 94, 500, 601, 602, 641, 642, 643, 644, 645}
_G_REFUSED = {
    2: "circular interpolation G2",
    3: "circular interpolation G3",
    91: "incremental positioning G91",
    93: "inverse-time feed G93",
    95: "per-revolution feed G95",
    5: "spline G5",
    28: "reference return G28",
    53: "machine coordinates G53",
}
_IGNORED_ADDR = set("NMSTHDOPQRLE")


class _Block:
    __slots__ = ("line", "pos", "vec", "rot", "feed_mm", "rapid")

    def __init__(self, line, pos, vec, rot, feed_mm, rapid):
        self.line, self.pos, self.vec, self.rot, self.feed_mm, self.rapid = line, pos, vec, rot, feed_mm, rapid


def _strip_comments(raw: str, path, line: int) -> str:
    body = raw.split(";", 1)[0]
    out = []
    depth = 0
    for ch in body:
        if ch == "(":
            depth += 1
        elif ch == ")":
            if depth == 0:
                raise ToolpathError("unbalanced ')'", path, line)
            depth -= 1
        elif depth == 0:
            out.append(ch)
    if depth:
        raise ToolpathError("unclosed '(' comment", path, line)
    return "".join(out).strip()


def _parse(path: str | os.PathLike[str]) -> tuple[list[_Block], str]:
    """Blocks with modal values resolved, and the orientation form used:
    'joint', 'vector' or 'none' (3-axis)."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    pos: list[float | None] = [None, None, None]
    rot = [0.0, 0.0]  # A, C (deg)
    vec = (0.0, 0.0, 1.0)
    feed_mm: float = math.nan  # mm/min
    scale = 1.0
    motion: int | None = None
    form_joint_line = form_vector_line = None
    motion_scale: float | None = None
    units_line: int | None = None
    blocks: list[_Block] = []

    for line, raw in enumerate(text.splitlines(), start=1):
        body = _strip_comments(raw, path, line).upper()
        if body.startswith("/"):
            body = body[1:]
        if not body or body.startswith("%") or body.startswith(":"):
            continue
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
            if m.group("vec"):
                vwords[m.group("vec")] = float(m.group("vnum"))
            elif m.group("addr"):
                words.append((m.group("addr"), float(m.group("num"))))
            # keywords ignored
        gs = [v for a, v in words if a == "G"]
        if any(g == 4 for g in gs):
            continue  # dwell: its X/F/P words are dwell times
        new_scale = None
        for g in gs:
            if g != int(g):
                raise ToolpathError(f"unsupported G{g:g}", path, line)
            g = int(g)
            if g in (0, 1):
                motion = g
            elif g in (20, 70, 700):
                new_scale = MM_PER_INCH
            elif g in (21, 71, 710):
                new_scale = 1.0
            elif g == 90:
                pass
            elif g in _G_REFUSED:
                raise ToolpathError(f"{_G_REFUSED[g]} is not supported", path, line)
            elif g not in _G_IGNORED:
                raise ToolpathError(f"unsupported G{g}", path, line)
        if new_scale is not None:
            if new_scale != scale:
                units_line = line
            scale = new_scale
        seen_lin = [False, False, False]
        seen_rot = False
        for a, v in words:
            if a in "XYZ":
                idx = "XYZ".index(a)
                pos[idx] = v * scale
                seen_lin[idx] = True
            elif a == "A":
                rot[0] = v
                seen_rot = True
            elif a == "C":
                rot[1] = v
                seen_rot = True
            elif a == "B":
                raise ToolpathError(
                    "B axis word: this machine has A and C rotary axes (B3= for a tool vector)", path, line
                )
            elif a == "F":
                if v <= 0:
                    raise ToolpathError(f"feed must be positive, got F{v:g}", path, line)
                feed_mm = v * scale
            elif a == "G" or a in _IGNORED_ADDR:
                pass
            elif a in "IJK":
                raise ToolpathError(
                    f"unsupported address {a} (arc centres and I/J/K tool vectors are not read; use A3/B3/C3)",
                    path,
                    line,
                )
            else:
                raise ToolpathError(f"unsupported address {a}", path, line)
        if seen_rot:
            form_joint_line = form_joint_line or line
        if vwords:
            form_vector_line = form_vector_line or line
            vec = (vwords.get("A3", 0.0), vwords.get("B3", 0.0), vwords.get("C3", 0.0))
        if form_joint_line and form_vector_line:
            raise ToolpathError(
                f"joint A/C words (line {form_joint_line}) mixed with tool-vector A3/B3/C3 words "
                f"(line {form_vector_line})",
                path,
                line,
            )
        if any(seen_lin) or seen_rot or vwords:
            if motion is None:
                raise ToolpathError("motion word with no motion mode (G0/G1) active", path, line)
            missing = [a for a, p in zip("XYZ", pos) if p is None]
            if missing:
                raise ToolpathError(f"missing field: {', '.join(missing)} not programmed yet", path, line)
            if motion_scale is None:
                motion_scale = scale
            elif scale != motion_scale:
                raise ToolpathError(
                    "unit mismatch: motion in other units than the earlier blocks (G20/G21 change)",
                    path,
                    units_line,
                )
            blocks.append(_Block(line, tuple(pos), vec, tuple(rot), feed_mm, motion == 0))

    form = "vector" if form_vector_line else ("joint" if form_joint_line else "none")
    if not blocks:
        raise ToolpathError("no motion blocks (G0/G1 with axis words)", path, None)
    return blocks, form


def read_gcode(path: str | os.PathLike[str], *, reversal_angle: float | None = REVERSAL_ANGLE_DEG) -> pl.DataFrame:
    """Read ISO G-code into the toolpath table (see the module docstring)."""
    blocks, form = _parse(path)
    lines = [b.line for b in blocks]
    xyz = np.array([b.pos for b in blocks], dtype=np.float64)
    if form == "joint":
        a = np.radians([b.rot[0] for b in blocks])
        c = np.radians([b.rot[1] for b in blocks])
        ijk = np.column_stack([np.sin(a) * np.sin(c), np.sin(a) * np.cos(c), np.cos(a)])
        if np.any(a != 0) or np.any(c != 0):
            warnings.warn(
                f"{path}: joint-space G-code (A/C words): x, y, z are the programmed machine X, Y, Z, "
                "not C_L in the workpiece frame; use read_gcode_joints and the machine kinematics "
                "for the full conversion",
                stacklevel=3,
            )
    else:
        ijk = np.array([b.vec for b in blocks], dtype=np.float64)
    feed = np.array([math.nan if b.rapid else b.feed_mm / 1000.0 for b in blocks])
    rapid = np.array([b.rapid for b in blocks])
    return finish(path, lines, xyz, ijk, feed, rapid, reversal_angle=reversal_angle)


def read_gcode_joints(path: str | os.PathLike[str]) -> pl.DataFrame:
    """Joint-space G-code as machine axis values.

    Columns ``block, line, X, Y, Z`` (mm), ``A, C`` (deg), ``feed`` (m/min,
    null on G0 and before the first F). A 3-axis program gives A = C = 0; a
    tool-vector program (A3/B3/C3) has no joint values and is refused.
    Duplicate consecutive blocks are kept (no validation beyond parsing).
    """
    blocks, form = _parse(path)
    if form == "vector":
        raise ToolpathError("tool-vector program (A3/B3/C3): no joint values; use read_toolpath", path, blocks[0].line)
    feed = [None if (b.rapid or math.isnan(b.feed_mm)) else b.feed_mm / 1000.0 for b in blocks]
    return pl.DataFrame(
        {
            "block": pl.Series(np.arange(len(blocks), dtype=np.int64)),
            "line": pl.Series([b.line for b in blocks], dtype=pl.Int64),
            "X": [b.pos[0] for b in blocks],
            "Y": [b.pos[1] for b in blocks],
            "Z": [b.pos[2] for b in blocks],
            "A": [b.rot[0] for b in blocks],
            "C": [b.rot[1] for b in blocks],
            "feed": pl.Series(feed, dtype=pl.Float64),
        },
        schema_overrides={c: pl.Float64 for c in "XYZAC"},
    )


def write_gcode(df: pl.DataFrame, path: Path, *, decimals: int = 6, comments: list[str] | None = None) -> None:
    """Siemens 840D tool-vector form: ``N.. G1 X Y Z A3= B3= C3= F`` with
    modal words left out when their printed value does not change (all three
    vector components are written whenever one changes)."""
    vd = decimals + 3
    out: list[str] = [f"; {ln}".rstrip() for c in (comments or []) for ln in (str(c).splitlines() or [""])]
    out += ["G90 G21 G94 G17", "TRAORI", "ORIWKS"]
    x, y, z, i, j, k = (df[c].to_numpy().astype(float) for c in "xyzijk")
    feed = df["feed"].to_numpy().astype(float) if "feed" in df.columns else np.full(len(x), np.nan)
    prev = {"G": None, "X": None, "Y": None, "Z": None, "V": None, "F": None}
    n = 0
    for r in range(len(x)):
        words = []
        g = "G0" if math.isnan(feed[r]) else "G1"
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
        if g == "G1":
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
