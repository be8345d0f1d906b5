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

import numpy as np

from ._common import RADIUS_TOLERANCE, ToolpathError

#: At least this many samples per full turn, whatever the tolerance.
MIN_STEPS_PER_TURN = 8
#: An arc may not need more samples than this (a tolerance far too small for its radius).
MAX_SAMPLES_PER_ARC = 1_000_000


class PathBuilder:
    """Rows in reading order; arcs are placeholders until :meth:`arrays`."""

    def __init__(self, path, chord_tolerance: float):
        if not (math.isfinite(chord_tolerance) and chord_tolerance > 0):
            raise ValueError(f"chord_tolerance must be > 0 mm, got {chord_tolerance!r}")
        self.path = path
        self.tol = float(chord_tolerance)
        self.lines: list[int] = []
        self.xyz: list[tuple[float, float, float]] = []
        self.ijk: list[tuple[float, float, float]] = []
        self.rot: list[tuple[float, float]] = []
        self.feed: list[float] = []
        self.rapid: list[bool] = []
        self.exempt: list[bool] = []
        self.op: list[str | None] = []
        # per arc: entry index, centre, axis n, e1, radius, sweep, axial start, axial rise, u0, rot0
        self._arcs: list[tuple] = []
        # the program declared inches (G20): the extent check then expects inch-sized travel
        self.declared_inch = False

    def __len__(self) -> int:
        return len(self.lines)

    def move(self, line, p, u, feed_m_min, rapid, op, rot=(0.0, 0.0), exempt=False) -> None:
        self.lines.append(line)
        self.xyz.append(p)
        self.ijk.append(u)
        self.rot.append(rot)
        self.feed.append(feed_m_min)
        self.rapid.append(rapid)
        self.exempt.append(exempt)
        self.op.append(op)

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
    ) -> float:
        """Add an arc from ``p0`` to ``p1`` (mm) about ``centre`` and the unit
        ``axis`` (counterclockwise about it), after ``extra_turns`` full turns.
        An end point at the start angle is a full turn when ``full_if_closed``.
        ``radius`` (if given) must match the start radius. Returns the arc
        length (mm). Refuses (ToolpathError at ``line``) a zero radius, an end
        point off the circle or a radius that does not match."""
        path = self.path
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
        rise = a1 - a0
        e1 = (r0v[0] / r0, r0v[1] / r0, r0v[2] / r0)
        idx = len(self.lines)
        self.move(line, tuple(p1), tuple(u1), feed_m_min, False, op, rot1)
        self._arcs.append((idx, (cx, cy, cz), (nx, ny, nz), e1, r0, theta, a0, rise, tuple(u0), tuple(rot0)))
        return math.hypot(theta * r0, rise)

    def steps(self, radius: float, sweep: float) -> int:
        """Samples of an arc of ``radius`` (mm) and ``sweep`` (rad)."""
        c = 1.0 - self.tol / radius
        step = 2.0 * math.acos(c) if c > -1.0 else math.pi
        step = min(step, 2.0 * math.pi / MIN_STEPS_PER_TURN)
        n = math.ceil(sweep / step - 1e-12)
        return max(1, n)

    def arrays(self):
        """(lines, xyz, ijk, rot, feed, rapid, exempt, op) with the arcs expanded."""
        lines = np.asarray(self.lines, dtype=np.int64)
        xyz = np.asarray(self.xyz, dtype=np.float64).reshape(-1, 3)
        ijk = np.asarray(self.ijk, dtype=np.float64).reshape(-1, 3)
        rot = np.asarray(self.rot, dtype=np.float64).reshape(-1, 2)
        feed = np.asarray(self.feed, dtype=np.float64)
        rapid = np.asarray(self.rapid, dtype=bool)
        exempt = np.asarray(self.exempt, dtype=bool)
        op = np.asarray(self.op, dtype=object)
        if not self._arcs:
            return lines, xyz, ijk, rot, feed, rapid, exempt, op
        idx = np.array([a[0] for a in self._arcs], dtype=np.int64)
        radius = np.array([a[4] for a in self._arcs])
        sweep = np.array([a[5] for a in self._arcs])
        counts = np.ones(len(lines), dtype=np.int64)
        nsteps = np.array([self.steps(r, s) for r, s in zip(radius, sweep)], dtype=np.int64)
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
        src = np.repeat(np.arange(len(lines)), counts)
        out = [a[src] for a in (lines, xyz, ijk, rot, feed, rapid, exempt, op)]
        # rows of each arc: k = 1..N, the last one the end point itself
        starts = np.cumsum(counts) - counts  # first output row of each entry
        within = np.arange(nsteps.sum()) - np.repeat(np.cumsum(nsteps) - nsteps, nsteps)  # 0..N-1 per arc
        arc_rows = np.repeat(starts[idx], nsteps) + within
        k = within + 1
        nrep = np.repeat(nsteps, nsteps)
        t = k / nrep
        centre = np.repeat(np.array([a[1] for a in self._arcs]), nsteps, axis=0)
        n = np.repeat(np.array([a[2] for a in self._arcs]), nsteps, axis=0)
        e1 = np.repeat(np.array([a[3] for a in self._arcs]), nsteps, axis=0)
        e2 = np.cross(n, e1)
        r = np.repeat(radius, nsteps)[:, None]
        phi = (np.repeat(sweep, nsteps) * t)[:, None]
        axial = (
            np.repeat(np.array([a[6] for a in self._arcs]), nsteps)
            + np.repeat(np.array([a[7] for a in self._arcs]), nsteps) * t
        )[:, None]
        pts = centre + r * (np.cos(phi) * e1 + np.sin(phi) * e2) + axial * n
        last = k == nrep
        pts[last] = xyz[idx]
        out[1][arc_rows] = pts
        u0 = np.repeat(np.array([a[8] for a in self._arcs]), nsteps, axis=0)
        u1 = np.repeat(ijk[idx], nsteps, axis=0)
        tt = t[:, None]
        u = u0 + tt * (u1 - u0)
        norm = np.linalg.norm(u, axis=1, keepdims=True)
        norm[norm == 0] = 1.0
        u = u / norm * np.linalg.norm(u1, axis=1, keepdims=True)
        u[last] = ijk[idx]
        out[2][arc_rows] = u
        rot0 = np.repeat(np.array([a[9] for a in self._arcs]), nsteps, axis=0)
        rot1 = np.repeat(rot[idx], nsteps, axis=0)
        out[3][arc_rows] = rot0 + tt * (rot1 - rot0)
        return tuple(out)
