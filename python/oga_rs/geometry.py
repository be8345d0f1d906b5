"""Tool-path geometry helpers (NumPy): tool axis from tilt/yaw, ball-tool C_L
from C_C, discrete curvature, chordal deviation and the curvature portions of
Algorithm 1 (thesis §2.3.6.1 / Ch.3 §2.1, Fig 3.10).

Vectors are (..., 3) float64 arrays in the workpiece frame; lengths in mm,
angles in degrees, curvature in mm⁻¹.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import polars as pl

__all__ = [
    "C0",
    "arc_length",
    "cc_from_cl_ball",
    "chordal_deviation",
    "cl_from_cc_ball",
    "polyline_curvature",
    "portions",
    "tool_axis",
]

#: Curvature bound of the "linear" portions of Algorithm 1 (thesis: C0 = 0.02 mm⁻¹).
C0 = 0.02


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def tool_axis(f: np.ndarray, n: np.ndarray, tilt_deg: float, yaw_deg: float = 0.0) -> np.ndarray:
    """Tool axis u from feed direction f, surface normal n, tilt θt and yaw θn
    (thesis §1.2.2, Fig 1.5: n tilted by θt in the (n, f) plane, then rotated
    by θn about n).

    Sign convention: the tilt leans the tool axis *towards* the feed
    direction, u·f = sin θt for θn = 0, as the thesis's (1.14)-(1.16) require
    (∠(m, u) = 90° − θt with m = R_n(θn)·f). With t = f∧n this is a rotation
    of n by −θt about t (a right-hand rotation by +θt about t would give
    u·f = −sin θt). The yaw is a right-hand rotation about n ((1.13)).
    f need not be exactly orthogonal to n: its component along n is removed.

    Parameters
    ----------
    f : numpy.ndarray (..., 3)
        Feed direction (workpiece frame; normalised here).
    n : numpy.ndarray (..., 3)
        Unit surface normal.
    tilt_deg : float
        Tilt angle θt, deg.
    yaw_deg : float
        Yaw angle θn, deg.

    Returns
    -------
    numpy.ndarray (..., 3)
        The unit tool axis u.
    """
    n = _unit(np.asarray(n, dtype=np.float64))
    f = np.asarray(f, dtype=np.float64)
    f = _unit(f - np.sum(f * n, axis=-1, keepdims=True) * n)
    tt, tn = np.radians(tilt_deg), np.radians(yaw_deg)
    m = np.cos(tn) * f + np.sin(tn) * np.cross(n, f)  # R_n(θn)·f, (1.12)
    return _unit(np.cos(tt) * n + np.sin(tt) * m)


def cl_from_cc_ball(cc: np.ndarray, n: np.ndarray, u: np.ndarray, r: float) -> np.ndarray:
    """Tool tip of a ball (hemispheric) tool of radius r touching at C_C with
    normal n: C_L = C_C + r·(n − u), thesis (1.1). C_E = C_C + r·n is the ball centre.

    Parameters
    ----------
    cc : numpy.ndarray (..., 3)
        Contact points C_C, mm.
    n : numpy.ndarray (..., 3)
        Unit surface normals at C_C.
    u : numpy.ndarray (..., 3)
        Unit tool axes.
    r : float
        Ball radius, mm.

    Returns
    -------
    numpy.ndarray (..., 3)
        Tool tips C_L, mm.
    """
    return np.asarray(cc) + r * (np.asarray(n) - np.asarray(u))


def cc_from_cl_ball(cl: np.ndarray, n: np.ndarray, u: np.ndarray, r: float) -> np.ndarray:
    """Inverse of :func:`cl_from_cc_ball` ((1.9) with R = 0).

    Parameters
    ----------
    cl : numpy.ndarray (..., 3)
        Tool tips C_L, mm.
    n : numpy.ndarray (..., 3)
        Unit surface normals.
    u : numpy.ndarray (..., 3)
        Unit tool axes.
    r : float
        Ball radius, mm.

    Returns
    -------
    numpy.ndarray (..., 3)
        Contact points C_C, mm.
    """
    return np.asarray(cl) - r * (np.asarray(n) - np.asarray(u))


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative polyline length s^k of (1.11), s[0] = 0.

    Parameters
    ----------
    points : numpy.ndarray (N, 3)
        Polyline vertices, mm.

    Returns
    -------
    numpy.ndarray (N,)
        Cumulative length at each vertex, mm.
    """
    p = np.asarray(points, dtype=np.float64)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def polyline_curvature(points: np.ndarray, normal: np.ndarray | None = None) -> np.ndarray:
    """Discrete (Menger) curvature of a polyline: 1/radius of the circle
    through each point and its two neighbours; the end points copy their
    neighbour. With ``normal`` (one vector or one per point) the result is
    signed: positive where the path bends towards the normal (concave when
    the normal is the surface normal on the tool side).

    Parameters
    ----------
    points : numpy.ndarray (N, 3)
        Polyline vertices, mm.
    normal : numpy.ndarray, optional
        One vector (3,) or one per point (N, 3) giving the sign.

    Returns
    -------
    numpy.ndarray (N,)
        Curvature, mm⁻¹ (signed with ``normal``).
    """
    p = np.asarray(points, dtype=np.float64)
    k = np.zeros(len(p))
    if len(p) < 3:
        return k
    a = p[1:-1] - p[:-2]
    b = p[2:] - p[1:-1]
    c = p[2:] - p[:-2]
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        kin = np.where(la * lb * lc > 0, 2.0 * cross / (la * lb * lc), 0.0)
    if normal is not None:
        nrm = np.broadcast_to(np.asarray(normal, dtype=np.float64), p.shape)[1:-1]
        with np.errstate(invalid="ignore", divide="ignore"):
            bend = b / lb[:, None] - a / la[:, None]
        kin = kin * np.where(np.sum(bend * nrm, axis=1) < 0, -1.0, 1.0)
    k[1:-1] = kin
    k[0], k[-1] = k[1], k[-2]
    return k


def chordal_deviation(curve: Callable[[np.ndarray], np.ndarray], p: np.ndarray, samples: int = 64) -> np.ndarray:
    """Largest distance between a curve and its chords, per segment.

    ``curve`` maps parameter values (N,) to points (N, 3); ``p`` (M,) are the
    parameters of the polyline vertices. Each segment is sampled at
    ``samples`` interior points. Returns (M-1,) deviations in mm.

    Parameters
    ----------
    curve : callable
        Parameter values (N,) → points (N, 3), mm.
    p : numpy.ndarray (M,)
        Parameters of the polyline vertices.
    samples : int
        Interior points sampled per segment.

    Returns
    -------
    numpy.ndarray (M-1,)
        Largest chord-to-curve distance per segment, mm.
    """
    p = np.asarray(p, dtype=np.float64)
    t = (np.arange(1, samples + 1) / (samples + 1))[None, :]
    q = p[:-1, None] + (p[1:] - p[:-1])[:, None] * t  # (M-1, S)
    pts = curve(q.ravel()).reshape(len(p) - 1, samples, 3)
    a = curve(p[:-1])
    b = curve(p[1:])
    d = b - a
    L2 = np.sum(d * d, axis=1)
    w = pts - a[:, None, :]
    lam = np.clip(np.sum(w * d[:, None, :], axis=2) / np.where(L2 > 0, L2, 1.0)[:, None], 0.0, 1.0)
    off = w - lam[..., None] * d[:, None, :]
    return np.sqrt(np.max(np.sum(off * off, axis=2), axis=1))


_KIND = {
    (0, 0): "linear",
    (1, 1): "concave_increasing",
    (1, -1): "concave_decreasing",
    (-1, 1): "convex_increasing",
    (-1, -1): "convex_decreasing",
}


def portions(curvature: np.ndarray, s: np.ndarray, c0: float = C0) -> pl.DataFrame:
    """Split a trajectory into the curvature portions of Algorithm 1
    (thesis §2.3.6.1, Fig 3.10).

    A sample is "linear" when |κ| ≤ c0; every run of linear samples is one
    portion, and every run of curved samples of one sign is split at its
    curvature peak (max |κ|) into an increasing and a decreasing portion.
    Positive κ is concave (bending towards the tool side), negative convex.
    Consecutive portions share their boundary index, as the thesis's
    i1, ..., i10 do, so the lengths add up to s[-1] − s[0].

    Returns one row per portion: ``portion`` (1..), ``kind`` (linear,
    concave_increasing, concave_decreasing, convex_increasing,
    convex_decreasing), ``i_start``, ``i_end``, ``s_start``, ``s_end``,
    ``length`` (mm) and ``peak`` (signed κ of largest magnitude, mm⁻¹).

    Parameters
    ----------
    curvature : numpy.ndarray (N,)
        Signed curvature per sample, mm⁻¹ (:func:`polyline_curvature`).
    s : numpy.ndarray (N,)
        Arc length per sample, mm.
    c0 : float
        Curvature bound of the linear portions, mm⁻¹ (Table 3.4: 0.02).

    Returns
    -------
    polars.DataFrame
        One row per portion, columns as above.
    """
    k = np.asarray(curvature, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    if k.shape != s.shape or k.ndim != 1 or len(k) < 2:
        raise ValueError("curvature and s must be 1-D arrays of the same length (≥ 2)")
    cls = np.where(np.abs(k) <= c0, 0, np.sign(k)).astype(int)
    change = np.flatnonzero(np.diff(cls) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(k)]])  # exclusive
    bounds: list[tuple[int, int, tuple[int, int]]] = []
    for a, b in zip(starts, ends):
        c = int(cls[a])
        if c == 0:
            bounds.append((a, b - 1, (0, 0)))
            continue
        pk = a + int(np.argmax(np.abs(k[a:b])))
        bounds.append((a, pk, (c, 1)))
        bounds.append((pk, b - 1, (c, -1)))
    # share boundaries: each portion ends where the next starts
    rows = []
    for idx, (a, b, kind) in enumerate(bounds):
        end = bounds[idx + 1][0] if idx + 1 < len(bounds) else b
        if end <= a:
            continue  # a peak at the very start or end of a run: no increasing/decreasing part
        seg = k[a : end + 1]
        peak = float(seg[int(np.argmax(np.abs(seg)))])
        rows.append((_KIND[kind], a, end, float(s[a]), float(s[end]), float(s[end] - s[a]), peak))
    return pl.DataFrame(
        {
            "portion": list(range(1, len(rows) + 1)),
            "kind": [r[0] for r in rows],
            "i_start": [r[1] for r in rows],
            "i_end": [r[2] for r in rows],
            "s_start": [r[3] for r in rows],
            "s_end": [r[4] for r in rows],
            "length": [r[5] for r in rows],
            "peak": [r[6] for r in rows],
        },
        schema={
            "portion": pl.Int64,
            "kind": pl.String,
            "i_start": pl.Int64,
            "i_end": pl.Int64,
            "s_start": pl.Float64,
            "s_end": pl.Float64,
            "length": pl.Float64,
            "peak": pl.Float64,
        },
    )
