"""LinuxCNC's stand-alone RS274/NGC interpreter as an oracle for the G-code reader.

``rs274 -g in.ngc out.txt`` (Debian ``linuxcnc-uspace``) prints the canonical
moves of a program: ``STRAIGHT_TRAVERSE(x, y, z, a, b, c, ...)``,
``STRAIGHT_FEED(...)`` and ``ARC_FEED(first_end, second_end, first_axis,
second_axis, rotation, axis_end_point, a, b, c, ...)`` with the feed of the
preceding ``SET_FEED_RATE``. :func:`disagreements` holds the rows of
:func:`oga_rs.io.gcode.read_gcode_joints` against them: every canonical move
ends at the last row of its block (X, Y, Z and the rotary words within
1e-4), with the oracle's feed where the block moves X, Y or Z, and every arc's
rows lie on the oracle's circle and sweep its direction and number of turns.

Used by ``tests/test_toolpath_dialects.py`` (on the project's own fixtures)
and by ``benchmarks/real_gcode_survey.py`` (on third-party programs that are
not in the repository).
"""

from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

CANONICAL_MOVES = ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED", "ARC_FEED")
#: The oracle prints positions with 4 decimals.
POSITION_TOLERANCE = 1e-4


@dataclass(frozen=True)
class CanonicalMove:
    """One motion of the oracle: kind, its printed arguments (lengths in mm,
    angles in deg), the feed (mm/min) in force and the print precision of its
    lengths (mm: 4 decimals of the program's unit)."""

    kind: str
    args: tuple[float, ...]
    feed_mm_min: float
    precision_mm: float = POSITION_TOLERANCE


@dataclass(frozen=True)
class OracleRun:
    """The oracle's moves, or its error text when it refused the program."""

    moves: list[CanonicalMove]
    error: str | None


def available() -> bool:
    """Whether ``rs274`` is on the PATH.

    Returns
    -------
    bool
        True when the interpreter can be run.
    """
    return shutil.which("rs274") is not None


def run(src: Path, workdir: Path, timeout_s: float = 60.0) -> OracleRun:
    """Run the oracle on one program.

    Parameters
    ----------
    src : pathlib.Path
        The G-code program.
    workdir : pathlib.Path
        Folder for the canonical output (the interpreter also runs there).
    timeout_s : float
        Seconds before the interpreter is stopped.

    Returns
    -------
    OracleRun
        The moves in order; ``error`` holds the interpreter's message when it
        stopped on an error (its moves up to there are kept).
    """
    out = workdir / (src.stem + ".canon")
    try:
        proc = subprocess.run(
            ["rs274", "-g", str(src), str(out)],
            capture_output=True,
            timeout=timeout_s,
            cwd=workdir,
            stdin=subprocess.DEVNULL,
            text=True,
        )
    except subprocess.TimeoutExpired:
        return OracleRun([], f"timeout after {timeout_s:g} s")
    moves: list[CanonicalMove] = []
    rate = math.nan
    scale = 1.0  # mm per printed length unit (the oracle prints in the program's unit)
    text = out.read_text(errors="replace") if out.exists() else ""
    for ln in text.splitlines():
        if "USE_LENGTH_UNITS(" in ln:
            scale = 25.4 if "CANON_UNITS_INCHES" in ln else 0.1 if "CANON_UNITS_CM" in ln else 1.0
        at = ln.find("SET_FEED_RATE(")
        if at >= 0:
            rate = float(ln[at + 14 : ln.index(")", at)]) * scale
        for name in CANONICAL_MOVES:
            at = ln.find(name + "(")
            if at >= 0:
                raw = [float(v) for v in ln[at + len(name) + 1 : ln.rindex(")")].split(",")]
                # lengths: x, y, z of a straight move; ends, centre and axis end of an arc
                lengths = (0, 1, 2) if name != "ARC_FEED" else (0, 1, 2, 3, 5)
                args = tuple(v * scale if k in lengths else v for k, v in enumerate(raw))
                moves.append(CanonicalMove(name, args, rate, POSITION_TOLERANCE * scale))
    err = (proc.stderr or "").strip()
    failed = proc.returncode != 0 or "error" in err.lower()
    return OracleRun(moves, (err.splitlines()[-1] if err else f"exit code {proc.returncode}") if failed else None)


def disagreements(moves: list[CanonicalMove], joints: pl.DataFrame, tilt_axis: str = "A") -> list[str]:
    """Where the reader's rows do not follow the oracle's moves.

    Parameters
    ----------
    moves : list of CanonicalMove
        The oracle's moves of the program.
    joints : polars.DataFrame
        :func:`oga_rs.io.gcode.read_gcode_joints` of the same program
        (``line``, ``X, Y, Z`` in mm, the tilt axis and ``C`` in deg, ``feed``
        in m/min).
    tilt_axis : {"A", "B"}
        The rotary word besides C.

    Returns
    -------
    list of str
        One message per disagreement (empty: the rows follow the oracle).
    """
    xyz = joints.select("X", "Y", "Z").to_numpy()
    rot = joints.select(tilt_axis, "C").to_numpy()
    lines = joints["line"].to_numpy()
    feed = joints["feed"].to_numpy().astype(float)
    ends = np.r_[np.flatnonzero(np.diff(lines)), len(lines) - 1] if len(lines) else np.zeros(0, dtype=int)
    tilt_at = 3 if tilt_axis == "A" else 4
    # Straight moves that go nowhere are compared on neither side: the oracle
    # emits some for modal words (G40 with G0 active), the reader keeps a
    # repeated block as its own row. Arcs are always kept (a full circle ends
    # where it starts).
    pose = np.column_stack([xyz, rot])
    first = np.r_[0, ends[:-1] + 1] if len(ends) else ends
    single = ends == first
    prev_pose = np.vstack([np.zeros((1, 5)), pose[ends[:-1]]]) if len(ends) else pose[:0]
    keep_ours = ~(single & np.all(np.abs(pose[ends] - prev_pose) <= 1e-12, axis=1))
    ends = ends[keep_ours]
    kept, last = [], (0.0, 0.0, 0.0, 0.0, 0.0)
    for mv in moves:
        here = (*mv.args[:3], mv.args[tilt_at], mv.args[5]) if mv.kind != "ARC_FEED" else None
        if here is None or here != last:
            kept.append(mv)
        if here is not None:
            last = here
        else:
            last = (math.nan,) * 5  # an arc's end is not compared here: never skip the move after it
    moves = kept
    if len(moves) != len(ends):
        return [f"{len(moves)} canonical moves, {len(ends)} blocks read (moves that go nowhere left out)"]
    out: list[str] = []
    for mv, e in zip(moves, ends):
        a, line = mv.args, int(lines[e])
        if mv.kind != "STRAIGHT_TRAVERSE" and not math.isnan(feed[e]):
            if abs(feed[e] * 1000 - mv.feed_mm_min) > 1e-3 * max(1.0, mv.precision_mm / POSITION_TOLERANCE):
                out.append(f"line {line}: feed {feed[e] * 1000:g} mm/min, oracle {mv.feed_mm_min:g}")
        elif mv.kind != "STRAIGHT_TRAVERSE" and not (e > 0 and np.allclose(xyz[e], xyz[e - 1])):
            # a null feed is only for rotary-only blocks (G93), whose feed is not a path feed
            out.append(f"line {line}: no feed on a feed move, oracle {mv.feed_mm_min:g} mm/min")
        tol = mv.precision_mm
        if mv.kind != "ARC_FEED":
            if not np.allclose(xyz[e], a[:3], atol=tol):
                out.append(f"line {line}: end {xyz[e].tolist()}, oracle {list(a[:3])}")
            if not np.allclose(rot[e], [a[tilt_at], a[5]], atol=POSITION_TOLERANCE):
                out.append(f"line {line}: {tilt_axis}, C {rot[e].tolist()}, oracle {[a[tilt_at], a[5]]}")
            continue
        f_end, s_end, f_c, s_c, rotation, ax_end = a[:6]
        for fa, sa, na in ((0, 1, 2), (2, 0, 1), (1, 2, 0)):
            if abs(xyz[e][fa] - f_end) < tol and abs(xyz[e][sa] - s_end) < tol and abs(xyz[e][na] - ax_end) < tol:
                break
        else:
            out.append(f"line {line}: arc end {xyz[e].tolist()}, oracle ({f_end}, {s_end}, {ax_end})")
            continue
        start = int(np.flatnonzero(lines == lines[e])[0])
        pts = xyz[max(start - 1, 0) : e + 1]
        d = np.column_stack([pts[:, fa] - f_c, pts[:, sa] - s_c])
        rad = np.hypot(d[:, 0], d[:, 1])
        # The printed centre is rounded to tol/2 per coordinate: distances to it vary
        # by up to 1.41 tol. A program's end point may also sit off its circle by
        # its own rounding (|r_end - r_start|, allowed by both interpreters).
        spiral = abs(rad[-1] - rad[0])
        if np.abs(rad - rad[0]).max() > 1.5 * tol + spiral + 1e-9 * rad[0]:
            out.append(f"line {line}: arc rows off the oracle's circle by {np.abs(rad - rad[0]).max():.3g} mm")
        ang = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        sweep = ang[-1] - ang[0]
        turns = int(abs(rotation))
        if np.sign(sweep) != np.sign(rotation) or not (
            2 * math.pi * (turns - 1) < abs(sweep) <= 2 * math.pi * turns + 1e-9
        ):
            out.append(f"line {line}: arc sweep {math.degrees(sweep):.3f} deg, oracle rotation {rotation:g}")
    return out
