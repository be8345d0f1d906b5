"""Generated long part programs for the planning benchmarks (bench_long_files.py).

Two programs of the character of real CAM output (their geometry is made up
here; no real file is copied):

* :func:`blade_finishing_5axis`: a 5-axis finishing program of about 35 000
  blocks (CL data, mm), a blade-like profile (a planar pressure side of 80 mm
  written as one straight block of 76 mm between two of 2 mm, a cambered suction side in chords
  of about 1 mm, and leading/trailing edges of r = 2.5 mm in dense 0.03 mm
  blocks), machined in a continuous spiral down the blade, tool axis near
  horizontal (A ≈ −84°: the surface normal tilted 6° up, with a small lead
  that varies along the pass) so that C follows the normal round the edges.
  Three operations (the blade in three height bands) joined by a retract,
  a rapid and an approach.
* :func:`camworks_like_3plus2`: a 3+2 program of about 9 800 blocks at its
  own block feeds (CAMWorks-like: FEDRAT per operation, slower plunges,
  RAPID links): a fixed tilted tool axis per operation (A = −20°/C = 30°
  and A = −35°/C = 210°), contour passes around a rounded rectangle boss
  (corner arcs r = 4 mm written as dense G1 chords within 2e-4 mm: the arcs
  the readers will read from CIRCLE/G2/G3 as such), offset pocket contours
  with sharp corners, drilling-like pecks, each repetition 6 mm deeper; rapids (``motion = "rapid"``,
  null feed) between passes.

Both return a toolpath table: ``block, line, x, y, z, i, j, k, feed``
(m/min, null = none programmed), ``motion`` ("feed" / "rapid").
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl


def _table(
    pts: list[np.ndarray], axes: list[np.ndarray], feeds: list[np.ndarray], motion: list[np.ndarray]
) -> pl.DataFrame:
    p = np.concatenate(pts)
    u = np.concatenate(axes)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    f = np.concatenate(feeds)
    m = np.concatenate(motion)
    n = len(p)
    return pl.DataFrame(
        {
            "block": np.arange(n),
            "line": np.arange(n) + 1,
            "x": p[:, 0],
            "y": p[:, 1],
            "z": p[:, 2],
            "i": u[:, 0],
            "j": u[:, 1],
            "k": u[:, 2],
            "feed": pl.Series(f, dtype=pl.Float64).fill_nan(None),
            "motion": pl.Series(m, dtype=pl.Utf8),
        }
    )


def _blade_section(le: float = 2.5, chord: float = 80.0, camber: float = 6.0):
    """Closed blade profile (counter-clockwise) as a list of (kind, points,
    outward normals): the pressure side y = −le (a straight line of `chord`
    mm), the trailing edge (half circle at x = chord), the suction side (a
    circular arc of sagitta `camber` + the edge radius), the leading edge
    (half circle at x = 0)."""
    pieces = []
    # pressure side: straight, from the leading to the trailing edge: a 76 mm block
    xs = np.array([0.0, 2.0, chord - 2.0, chord])
    p = np.stack([xs, np.full_like(xs, -le)], axis=1)
    pieces.append(("line", p, np.tile([0.0, -1.0], (len(xs), 1))))
    # trailing edge: half circle about (chord, 0) from -90° to +90°, dense chords
    n_edge = 260
    th = np.linspace(-math.pi / 2, math.pi / 2, n_edge + 1)[1:]
    pieces.append(
        (
            "edge",
            np.stack([chord + le * np.cos(th), le * np.sin(th)], axis=1),
            np.stack([np.cos(th), np.sin(th)], axis=1),
        )
    )
    # suction side: arc from (chord, le) to (0, le) bulging by camber, chords ~1 mm
    half = chord / 2
    rad = (half**2 + camber**2) / (2 * camber)
    cy = le + camber - rad
    a0 = math.atan2(le - cy, half)
    n_suc = 90
    th = np.linspace(a0, math.pi - a0, n_suc + 1)[1:]
    pieces.append(
        (
            "suction",
            np.stack([half + rad * np.cos(th), cy + rad * np.sin(th)], axis=1),
            np.stack([np.cos(th), np.sin(th)], axis=1),
        )
    )
    # leading edge: half circle about (0, 0) from +90° to 270°
    th = np.linspace(math.pi / 2, 3 * math.pi / 2, n_edge + 1)[1:]
    pieces.append(
        ("edge", np.stack([le * np.cos(th), le * np.sin(th)], axis=1), np.stack([np.cos(th), np.sin(th)], axis=1))
    )
    return pieces


def blade_finishing_5axis(target_blocks: int = 35_000, feed_m_min: float = 2.0) -> pl.DataFrame:
    """About `target_blocks` blocks of 5-axis blade finishing (see the module doc)."""
    pieces = _blade_section()
    per_rev = sum(len(p[1]) for p in pieces) - 1  # the pressure side's first point repeats the last of the leading edge
    ops = 3
    revs_per_op = max(1, round((target_blocks - 12) / ops / per_rev))
    dz = 0.25  # mm per revolution (spiral pitch)
    ball = 4.0  # C_L offset from the surface along the normal (ball radius), mm
    pts, axes, feeds, motion = [], [], [], []
    z_top = 0.0
    # the blade centred on the C axis: its mid-chord at the workpiece origin
    x_off, y_off = -40.0, 0.0
    for _ in range(ops):
        ring_xy, ring_n = [], []
        for kind, p, nrm in pieces:
            q = p if not ring_xy else p[(1 if kind == "line" else 0) :]
            ring_xy.append(q)
            ring_n.append(nrm if not ring_n else nrm[(1 if kind == "line" else 0) :])
        ring_xy = np.concatenate(ring_xy)[:-1]
        ring_n = np.concatenate(ring_n)[:-1]
        # arc-length fraction along the ring for the spiral descent
        seg = np.linalg.norm(np.diff(np.vstack([ring_xy, ring_xy[:1]]), axis=0), axis=1)
        frac = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / seg.sum()
        xy = np.tile(ring_xy, (revs_per_op, 1))
        nn = np.tile(ring_n, (revs_per_op, 1))
        rev = np.repeat(np.arange(revs_per_op), len(ring_xy)) + np.tile(frac, revs_per_op)
        z = z_top - 2.0 - dz * rev
        # tool axis: the horizontal normal tilted up by 6° ± 2° (slow variation)
        tilt = np.radians(6.0 + 2.0 * np.sin(2 * math.pi * rev / 7.0))
        u = np.stack([nn[:, 0] * np.cos(tilt), nn[:, 1] * np.cos(tilt), np.sin(tilt)], axis=1)
        # C_L = C_C + r (n − u) for a ball: the tip below the ball centre along u
        cl = np.stack([xy[:, 0] + x_off, xy[:, 1] + y_off, z], axis=1) + ball * (
            np.stack([nn[:, 0], nn[:, 1], np.zeros(len(nn))], axis=1) - u
        )
        u0 = u[0]
        # approach: from 10 mm out along the normal, at the cutting feed (a link)
        start = cl[0] + 10.0 * np.array([nn[0, 0], nn[0, 1], 0.0])
        clear = np.array([start[0], start[1], 30.0])
        pts.append(np.vstack([clear, start]))
        axes.append(np.vstack([u0, u0]))
        feeds.append(np.array([np.nan, np.nan]))
        motion.append(np.array(["rapid", "rapid"]))
        pts.append(cl)
        axes.append(u)
        f = np.full(len(cl), feed_m_min)
        f[0] = 0.5 * feed_m_min  # approach block at half feed
        feeds.append(f)
        motion.append(np.full(len(cl), "feed"))
        # retract along the normal then up
        end = cl[-1] + 10.0 * np.array([nn[-1, 0], nn[-1, 1], 0.0])
        pts.append(np.vstack([end, [end[0], end[1], 30.0]]))
        axes.append(np.vstack([u[-1], u[-1]]))
        feeds.append(np.array([feed_m_min, np.nan]))
        motion.append(np.array(["feed", "rapid"]))
        z_top = z[-1]
    return _table(pts, axes, feeds, motion)


def _rounded_rect(w: float, h: float, r: float, tol: float = 1e-3, start_mid: bool = True) -> np.ndarray:
    """Closed rounded rectangle (centre 0, counter-clockwise), corner arcs of
    radius r as chords within `tol`; straight sides one block each."""
    step = 2 * math.sqrt(max(2 * r * tol - tol * tol, 1e-12))
    n_arc = max(2, math.ceil((math.pi / 2) * r / step))
    out = []
    corners = [
        (w / 2 - r, h / 2 - r, 0.0),
        (-w / 2 + r, h / 2 - r, math.pi / 2),
        (-w / 2 + r, -h / 2 + r, math.pi),
        (w / 2 - r, -h / 2 + r, 1.5 * math.pi),
    ]
    for cx, cy, a0 in corners:
        th = np.linspace(a0, a0 + math.pi / 2, n_arc + 1)
        out.append(np.stack([cx + r * np.cos(th), cy + r * np.sin(th)], axis=1))
    p = np.concatenate(out)
    if start_mid:  # start in the middle of the right side
        p = np.vstack([[w / 2, 0.0], p[: len(p)], [w / 2, 0.0]])
        p = p[np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9])]
    return p


def _rot_frame(a_deg: float, c_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Tool axis u(A, C) and a rotation taking the local (x, y, z = u) frame of
    a 3+2 setup into the workpiece frame."""
    a, c = math.radians(a_deg), math.radians(c_deg)
    u = np.array([math.sin(a) * math.sin(c), math.sin(a) * math.cos(c), math.cos(a)])
    ex = np.cross([0.0, 0.0, 1.0], u) if abs(u[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    ex /= np.linalg.norm(ex)
    ey = np.cross(u, ex)
    return u, np.stack([ex, ey, u], axis=1)


def camworks_like_3plus2(target_blocks: int = 9_800) -> pl.DataFrame:
    """About `target_blocks` blocks of a 3+2 program with block feeds and rapids
    (see the module doc). Feeds: contour 1.5 m/min, pocket 1.2 m/min, plunge
    0.3 m/min, drilling 0.15 m/min."""
    pts, axes, feeds, motion = [], [], [], []

    def emit(local: np.ndarray, feed: float | None, kind: str, frame, origin):
        u, rot = frame
        p = origin + local @ rot.T
        pts.append(p)
        axes.append(np.tile(u, (len(p), 1)))
        feeds.append(np.full(len(p), np.nan if feed is None else feed))
        motion.append(np.full(len(p), kind))

    setups = [((-20.0, 30.0), np.array([10.0, -5.0, 0.0])), ((-35.0, 210.0), np.array([-15.0, 10.0, 0.0]))]
    blocks, rep = 0, 0
    while blocks < target_blocks:
        for (a, c), origin in setups:
            frame = _rot_frame(a, c)
            # contour passes: rounded rectangle 60 x 40, r = 4, 6 depths of 1 mm
            for d in range(6):
                ring = _rounded_rect(60.0 + 8.0, 40.0 + 8.0, 4.0, tol=2e-4)
                zc = -1.0 - d - 6.0 * rep
                p = np.column_stack([ring, np.full(len(ring), zc)])
                emit(
                    np.array([[p[0, 0] + 5.0, p[0, 1], 10.0], [p[0, 0] + 5.0, p[0, 1], zc + 1.0]]),
                    None,
                    "rapid",
                    frame,
                    origin,
                )
                emit(np.array([[p[0, 0] + 5.0, p[0, 1], zc]]), 0.3, "feed", frame, origin)  # plunge
                emit(p, 1.5, "feed", frame, origin)
                emit(
                    np.array([[p[-1, 0] + 5.0, p[-1, 1], zc], [p[-1, 0] + 5.0, p[-1, 1], 10.0]]),
                    None,
                    "rapid",
                    frame,
                    origin,
                )
            # offset pocket contours with sharp corners (a zig of offsets), 2 depths
            for d in range(2):
                zc = -0.5 - 0.5 * d - 6.0 * rep
                emit(np.array([[0.0, 0.0, 10.0], [0.0, 0.0, zc + 1.0]]), None, "rapid", frame, origin)
                emit(np.array([[0.0, 0.0, zc]]), 0.3, "feed", frame, origin)
                loops = []
                for k in range(1, 6):
                    hw, hh = 3.0 * k, 2.0 * k
                    loops.append([[hw, -hh + 1.0], [hw, hh], [-hw, hh], [-hw, -hh], [hw, -hh]])
                pk = np.array([q for loop in loops for q in loop], dtype=float)
                emit(np.column_stack([pk, np.full(len(pk), zc)]), 1.2, "feed", frame, origin)
                emit(np.array([[pk[-1, 0], pk[-1, 1], 10.0]]), None, "rapid", frame, origin)
            # drilling-like pecks at 6 holes
            for hx, hy in [(-20.0, -12.0), (0.0, -12.0), (20.0, -12.0), (-20.0, 12.0), (0.0, 12.0), (20.0, 12.0)]:
                emit(np.array([[hx, hy, 10.0], [hx, hy, 1.0]]), None, "rapid", frame, origin)
                for depth in (-2.0, -4.0, -6.0):
                    emit(np.array([[hx, hy, depth]]), 0.15, "feed", frame, origin)
                    emit(np.array([[hx, hy, 1.0]]), None, "rapid", frame, origin)
            blocks = sum(len(p) for p in pts)
            if blocks >= target_blocks:
                break
        rep += 1
    return _table(pts, axes, feeds, motion)


def nominal_time(df: pl.DataFrame, rapid_mm_s: np.ndarray | None = None) -> float:
    """Time at the programmed feeds: Σ block length / block feed (s), rapid
    blocks at `rapid_mm_s` (per block, mm/s; None: skipped)."""
    p = df.select("x", "y", "z").to_numpy()
    ln = np.linalg.norm(np.diff(p, axis=0), axis=1)
    f = df["feed"].fill_null(float("nan")).to_numpy()[1:] * 1000.0 / 60.0
    rapid = (df["motion"] == "rapid").to_numpy()[1:]
    t = float(np.sum(ln[~rapid] / f[~rapid]))
    if rapid_mm_s is not None:
        t += float(np.sum(ln[rapid] / rapid_mm_s[1:][rapid]))
    return t
