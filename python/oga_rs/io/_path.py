"""Accumulates the moves a reader interprets and expands arcs into rows.

Readers append straight moves (one row each) and arcs (checked here, sampled
at the end in one vectorised pass, so that arcs cost little more to read than
lines). An arc is given by its start and end point, a centre and a unit axis
n; it runs counterclockwise about n (right-hand rule: clockwise when looking
along n), its radial part on the circle through the start point, its axial
part (along n) linear in the angle (a helix when start and end differ along
n). It is sampled with the fewest equal angular steps whose chord error
``r (1 - cos(step / 2))`` stays within the chordal tolerance; the last sample
is the programmed end point itself. The tool axis and any rotary axis values
are interpolated linearly in the angle (the tool axis renormalised).
"""

from __future__ import annotations

import math
from array import array

import numpy as np
import polars as pl

from .. import _core
from ._common import RADIUS_TOLERANCE, ToolpathError

#: At least this many samples per full turn, whatever the tolerance.
MIN_STEPS_PER_TURN = 8
#: An arc may not need more samples than this (a tolerance far too small for its radius).
MAX_SAMPLES_PER_ARC = 1_000_000


def arc_geometry(path, line, p0, p1, centre, axis, radius, extra_turns, full_if_closed, what):
    """One arc's checks and geometry, scalar: the reference of
    :meth:`PathBuilder._geometry` and the source of its messages. Returns
    (unit axis, start radius, sweep rad); raises ToolpathError at ``line``."""
    nx, ny, nz = axis
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not (nn > 0.5 and math.isfinite(nn)):
        raise ToolpathError(f"{what}: axis ({nx:g}, {ny:g}, {nz:g}) is not a direction", path, line)
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    cx, cy, cz = centre
    d0 = (p0[0] - cx, p0[1] - cy, p0[2] - cz)
    d1 = (p1[0] - cx, p1[1] - cy, p1[2] - cz)
    a0 = d0[0] * nx + d0[1] * ny + d0[2] * nz
    a1 = d1[0] * nx + d1[1] * ny + d1[2] * nz
    r0v = (d0[0] - a0 * nx, d0[1] - a0 * ny, d0[2] - a0 * nz)
    r1v = (d1[0] - a1 * nx, d1[1] - a1 * ny, d1[2] - a1 * nz)
    r0 = math.sqrt(r0v[0] ** 2 + r0v[1] ** 2 + r0v[2] ** 2)
    r1 = math.sqrt(r1v[0] ** 2 + r1v[1] ** 2 + r1v[2] ** 2)
    if not (math.isfinite(r0) and math.isfinite(r1)):
        raise ToolpathError(f"{what}: non-finite geometry", path, line)
    tol_r = RADIUS_TOLERANCE + 1e-5 * max(r0, r1)
    if r0 <= tol_r:
        raise ToolpathError(f"{what}: the start point lies on the axis (radius {r0:.6g} mm)", path, line)
    if abs(r1 - r0) > tol_r:
        raise ToolpathError(
            f"{what}: the end point is not on the circle: radius {r0:.6g} mm at the start, {r1:.6g} mm at "
            f"the end (tolerance {tol_r:.3g} mm); check the centre and the plane",
            path,
            line,
        )
    if radius is not None and abs(abs(radius) - r0) > tol_r:
        raise ToolpathError(
            f"{what}: programmed radius {abs(radius):.6g} mm but the start point is {r0:.6g} mm from the centre",
            path,
            line,
        )
    cr = (r0v[1] * r1v[2] - r0v[2] * r1v[1], r0v[2] * r1v[0] - r0v[0] * r1v[2], r0v[0] * r1v[1] - r0v[1] * r1v[0])
    sin_t = (cr[0] * nx + cr[1] * ny + cr[2] * nz) / (r0 * r1)
    cos_t = (r0v[0] * r1v[0] + r0v[1] * r1v[1] + r0v[2] * r1v[2]) / (r0 * r1)
    theta = math.atan2(sin_t, cos_t)
    if abs(theta) * r0 <= tol_r:  # end at the start angle
        theta = 2.0 * math.pi if full_if_closed else 0.0
    elif theta < 0.0:
        theta += 2.0 * math.pi
    theta += 2.0 * math.pi * extra_turns
    if theta <= 0.0:
        raise ToolpathError(f"{what}: zero sweep", path, line)
    return (nx, ny, nz), r0, theta


class PathBuilder:
    """Rows in reading order; arcs are placeholders until :meth:`arrays`."""

    def __init__(self, path, chord_tolerance: float):
        if not (math.isfinite(chord_tolerance) and chord_tolerance > 0):
            raise ValueError(f"chord_tolerance must be > 0 mm, got {chord_tolerance!r}")
        self.path = path
        self.tol = float(chord_tolerance)
        # typed buffers: appending is as cheap as to a list, and NumPy reads them without conversion
        self.lines = array("q")
        self.xyz = array("d")  # 3 per row
        self.ijk = array("d")  # 3 per row
        self.rot = array("d")  # 2 per row
        self.feed = array("d")
        self.rapid = array("b")
        self.exempt = array("b")
        # operation names as codes into _op_names (an object array of names per row is slow to expand and convert)
        self.op = array("q")
        self._op_names: list[str | None] = [None]
        self._op_code: dict[str | None, int] = {None: 0}
        # per arc, as programmed (buffers read by NumPy at the end): the row
        # of its end point, start point, centre, axis, u0, rot0 (3, 3, 3, 3, 2
        # per arc), radius (NaN: none), extra turns, full_if_closed, G93 1/min
        # (NaN: none); its name for messages
        self._arc_row = array("q")
        # list.extend of a tuple is several times cheaper per value than array.extend
        self._arc_vec: list[float] = []  # p0, centre, axis, u0, rot0: 14 per arc
        self._arc_radius: list[float] = []
        self._arc_turns: list[int] = []
        self._arc_full: list[bool] = []
        self._arc_inverse: list[float] = []
        self._arc_what: list[str] = []
        # the program declared inches (G20): the extent check then expects inch-sized travel
        self.declared_inch = False

    def points(self) -> np.ndarray:
        """The rows' end points so far, (N, 3) mm (a copy)."""
        return np.frombuffer(self.xyz, dtype=np.float64).reshape(-1, 3).copy()

    def set_points(self, xyz: np.ndarray) -> None:
        """Replace the rows' end points (N, 3) mm (a reader filling in axes not yet programmed)."""
        self.xyz = array("d", np.ascontiguousarray(xyz, dtype=np.float64).ravel())

    def __len__(self) -> int:
        return len(self.lines)

    def move(self, line, p, u, feed_m_min, rapid, op, rot=(0.0, 0.0), exempt=False) -> None:
        self.lines.append(line)
        self.xyz.extend(p)
        self.ijk.extend(u)
        self.rot.extend(rot)
        self.feed.append(feed_m_min)
        self.rapid.append(rapid)
        self.exempt.append(exempt)
        code = self._op_code.get(op)
        if code is None:
            code = self._op_code[op] = len(self._op_names)
            self._op_names.append(op)
        self.op.append(code)

    def arc(
        self,
        line,
        p0,
        p1,
        centre,
        axis,
        u0,
        u1,
        feed_m_min,
        op,
        *,
        radius=None,
        extra_turns=0,
        full_if_closed=True,
        rot0=(0.0, 0.0),
        rot1=(0.0, 0.0),
        what="arc",
        inverse_time=None,
    ) -> None:
        """Add an arc from ``p0`` to ``p1`` (mm) about ``centre`` and the unit
        ``axis`` (counterclockwise about it), after ``extra_turns`` full turns.
        An end point at the start angle is a full turn when ``full_if_closed``.
        ``radius`` (if given) must match the start radius. With
        ``inverse_time`` (G93, 1/min) the feed is the arc length times it.

        The geometry is checked for all arcs at once in :meth:`arrays` (a
        ToolpathError at the arc's line for a zero radius, an end point off the
        circle or a radius that does not match; see :func:`arc_geometry`):
        per-arc Python work here would cost several times a straight block."""
        self.move(line, p1, u1, feed_m_min, False, op, rot1)
        self._arc_row.append(len(self.lines) - 1)
        self._arc_vec.extend((*p0, *centre, *axis, *u0, *rot0))
        self._arc_radius.append(math.nan if radius is None else radius)
        self._arc_turns.append(extra_turns)
        self._arc_full.append(full_if_closed)
        self._arc_inverse.append(math.nan if inverse_time is None else inverse_time)
        self._arc_what.append(what)

    def _arc_data(self) -> dict[str, np.ndarray]:
        """The arcs' buffers as arrays (one row per arc)."""
        vec = np.array(self._arc_vec, dtype=np.float64).reshape(-1, 14)
        return {
            "row": np.frombuffer(self._arc_row, dtype=np.int64),
            "p0": vec[:, 0:3],
            "centre": vec[:, 3:6],
            "axis": vec[:, 6:9],
            "u0": vec[:, 9:12],
            "rot0": vec[:, 12:14],
            "radius": np.array(self._arc_radius, dtype=np.float64),
            "turns": np.array(self._arc_turns, dtype=np.int64),
            "full": np.array(self._arc_full, dtype=bool),
            "inverse": np.array(self._arc_inverse, dtype=np.float64),
        }

    def _geometry(self, arcs: dict[str, np.ndarray], xyz: np.ndarray, lines: np.ndarray):
        """Per arc (vectorised): centre, unit axis n, e1, radius, sweep, axial
        start and rise; the first arc that fails a check raises through
        :func:`arc_geometry`, which says why."""
        idx, p0, c, ax = arcs["row"], arcs["p0"], arcs["centre"], arcs["axis"]
        radius, turns, full = arcs["radius"], arcs["turns"], arcs["full"]
        p1 = xyz[idx]
        with np.errstate(all="ignore"):
            nn = np.sqrt(ax[:, 0] * ax[:, 0] + ax[:, 1] * ax[:, 1] + ax[:, 2] * ax[:, 2])
            n = ax / nn[:, None]
            d0, d1 = p0 - c, p1 - c
            a0 = d0[:, 0] * n[:, 0] + d0[:, 1] * n[:, 1] + d0[:, 2] * n[:, 2]
            a1 = d1[:, 0] * n[:, 0] + d1[:, 1] * n[:, 1] + d1[:, 2] * n[:, 2]
            r0v = d0 - a0[:, None] * n
            r1v = d1 - a1[:, None] * n
            r0 = np.sqrt(r0v[:, 0] ** 2 + r0v[:, 1] ** 2 + r0v[:, 2] ** 2)
            r1 = np.sqrt(r1v[:, 0] ** 2 + r1v[:, 1] ** 2 + r1v[:, 2] ** 2)
            tol_r = RADIUS_TOLERANCE + 1e-5 * np.maximum(r0, r1)
            cr = np.cross(r0v, r1v)
            sin_t = (cr[:, 0] * n[:, 0] + cr[:, 1] * n[:, 1] + cr[:, 2] * n[:, 2]) / (r0 * r1)
            cos_t = (r0v[:, 0] * r1v[:, 0] + r0v[:, 1] * r1v[:, 1] + r0v[:, 2] * r1v[:, 2]) / (r0 * r1)
            theta = np.arctan2(sin_t, cos_t)
            closed = np.abs(theta) * r0 <= tol_r
            theta = np.where(
                closed, np.where(full, 2.0 * math.pi, 0.0), np.where(theta < 0.0, theta + 2.0 * math.pi, theta)
            )
            theta = theta + 2.0 * math.pi * turns
            bad = (
                ~((nn > 0.5) & np.isfinite(nn))
                | ~(np.isfinite(r0) & np.isfinite(r1))
                | (r0 <= tol_r)
                | (np.abs(r1 - r0) > tol_r)
                | (~np.isnan(radius) & (np.abs(np.abs(radius) - r0) > tol_r))
                | ~(theta > 0.0)
            )
        for k in np.flatnonzero(bad):
            arc_geometry(
                self.path,
                int(lines[idx[k]]),
                tuple(p0[k]),
                tuple(p1[k]),
                tuple(c[k]),
                tuple(ax[k]),
                None if math.isnan(radius[k]) else float(radius[k]),
                int(turns[k]),
                bool(full[k]),
                self._arc_what[k],
            )  # raises (a borderline case the vector test flagged but the scalar check passes goes on)
        e1 = r0v / r0[:, None]
        return idx, c, n, e1, r0, theta, a0, a1 - a0

    def steps(self, radius: float, sweep: float) -> int:
        """Samples of an arc of ``radius`` (mm) and ``sweep`` (rad)."""
        c = 1.0 - self.tol / radius
        step = 2.0 * math.acos(c) if c > -1.0 else math.pi
        step = min(step, 2.0 * math.pi / MIN_STEPS_PER_TURN)
        n = math.ceil(sweep / step - 1e-12)
        return max(1, n)

    def step_counts(self, radius: np.ndarray, sweep: np.ndarray) -> np.ndarray:
        """:meth:`steps` of many arcs at once."""
        with np.errstate(all="ignore"):
            c = 1.0 - self.tol / radius
            step = np.where(c > -1.0, 2.0 * np.arccos(np.maximum(c, -1.0)), math.pi)
        step = np.minimum(step, 2.0 * math.pi / MIN_STEPS_PER_TURN)
        return np.maximum(1, np.ceil(sweep / step - 1e-12)).astype(np.int64)

    def arrays(self):
        """(lines, xyz, ijk, rot, feed, rapid, exempt, operation) with the arcs
        expanded; ``operation`` a polars string Series (null: none)."""
        lines = np.frombuffer(self.lines, dtype=np.int64).copy()
        xyz = self.points()
        ijk = np.frombuffer(self.ijk, dtype=np.float64).reshape(-1, 3).copy()
        rot = np.frombuffer(self.rot, dtype=np.float64).reshape(-1, 2).copy()
        feed = np.frombuffer(self.feed, dtype=np.float64).copy()
        rapid = np.frombuffer(self.rapid, dtype=np.int8).astype(bool)
        exempt = np.frombuffer(self.exempt, dtype=np.int8).astype(bool)
        op = np.frombuffer(self.op, dtype=np.int64).copy()
        if not self._arc_row:
            return lines, xyz, ijk, rot, feed, rapid, exempt, self._operations(op)
        arcs = self._arc_data()
        idx, centre_a, n_a, e1_a, radius, sweep, axial0, rise = self._geometry(arcs, xyz, lines)
        inverse = arcs["inverse"]
        timed = ~np.isnan(inverse)
        if timed.any():  # G93: F is 1/min, the feed the arc length per that time
            length = np.hypot(sweep * radius, rise)
            feed[idx[timed]] = length[timed] * inverse[timed] / 1000.0
        counts = np.ones(len(lines), dtype=np.int64)
        nsteps = self.step_counts(radius, sweep)
        big = nsteps > MAX_SAMPLES_PER_ARC
        if big.any():
            b = int(np.argmax(big))
            raise ToolpathError(
                f"arc needs {nsteps[b]} samples at the chordal tolerance {self.tol:g} mm (radius {radius[b]:.6g} mm); "
                "use a larger chord_tolerance",
                self.path,
                int(lines[idx[b]]),
            )
        counts[idx] = nsteps
        # np.repeat, not a gather through an index array: several times faster
        out = [np.repeat(a, counts) for a in (lines, feed, rapid, exempt, op)]
        # the arcs' parameters t = k/N, k = 1..N, and cos, sin of phi = sweep t in NumPy (its
        # trigonometry, as before); the rows themselves in the core (arc_rows.rs)
        within = np.arange(nsteps.sum()) - np.repeat(np.cumsum(nsteps) - nsteps, nsteps)  # 0..N-1 per arc
        t = (within + 1) / np.repeat(nsteps, nsteps)
        phi = np.repeat(sweep, nsteps) * t
        geometry = np.column_stack([centre_a, n_a, e1_a, radius, axial0, rise, arcs["u0"], arcs["rot0"]])
        rows = _core.arc_rows(
            np.column_stack([xyz, ijk, rot]), geometry, np.ascontiguousarray(idx), nsteps, np.cos(phi), np.sin(phi)
        )
        lines_o, feed_o, rapid_o, exempt_o, op_o = out
        return lines_o, rows[:, 0:3], rows[:, 3:6], rows[:, 6:8], feed_o, rapid_o, exempt_o, self._operations(op_o)

    def _operations(self, codes: np.ndarray) -> pl.Series:
        """The operation name of each row (null: none)."""
        return pl.Series("operation", self._op_names, dtype=pl.Utf8).gather(codes)
