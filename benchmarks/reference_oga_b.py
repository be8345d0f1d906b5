"""Plain Python/NumPy reference of OGA(b) on K^F (case b2), thesis §2.3.6.2.

An independent implementation of the algorithm of rust/src/oga.rs (no Rust in
the loop), kept for the speed ratio of issue 6 (benchmarks/bench_search.py) and
as a cross-check of the core (tests/test_reference_oga.py):

* fixed horizon of N samples; at instant k every tuned axis gets the
  first-step candidates W_a of (2.60): K^F_k + δ, δ in U_a of (2.51) with the
  step (2.56), n (2.57) and m (2.58); the candidate gain is held over the
  horizon (2.61); the first gain is kept and the horizon recedes by one sample;
* every axis's candidates are simulated once from a copy of its drive state
  (plain-Python drive, benchmarks/reference_drive.py) and the combinations
  share them (the axes are independent dynamic systems; only ε_C couples them);
* cost (2.24): Σ ε_C² over the horizon samples k+1..k+N, + λ^F·(ΔK^F)²;
* constraints (2.29)-(2.38): velocity, acceleration, jerk by the backward
  differences (2.30) with the already simulated history, |I|/I^max(V_m) and
  |ΔI|/ΔI^max at the current-loop rate; relative rule where holding the
  current gain already violates a limit (ARCHITECTURE.md): a candidate is
  admissible when, constraint by constraint, it stays under max(1, holding);
* ties: costs within 1e-9 (relative) + 1 nm RMS (absolute, (1e-6 mm)² per
  horizon point) of the minimum go to the smallest gain change, then to the
  first combination (axes in order, the last one varying fastest).

Contour error (NumPy, vectorised over combinations and horizon samples): FKT of
the joint points (kinematics convention of rust/src/kinematics.rs); ε_L foot
point of the actual C_L on the reference C_L polyline, searched over the whole
reference window (2.21)-(2.22) of the sample; actual C_C by (1.9) with n of
(1.16)/(1.17) from the actual tool axis and the reference feed at the foot
point; ε_C = distance to the reference C_C polyline inside the window by the
three regions (1.18)-(1.20) (clamped point-to-segment distance of the closest
segment), signed by (1.21) with the normal interpolated at the foot point.
The reference contact points, normals and feeds of the reference path (a
property of the part program, computed once before any search) are taken from
``oga_rs.ContourReference.contacts()``; everything a search evaluates per
candidate is computed here.

Differences with the core that are deliberate: the core tracks the closest
segment by local descent from the previous match (amortised O(1)); this
reference takes the global minimum over the window. They agree as long as the
path does not come back within µm of itself inside one window.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from benchmarks.reference_drive import ReferenceDrive

AXES = ("X", "Y", "Z", "A", "C")
TIE_RTOL = 1e-9
TIE_ATOL_PER_POINT = 1e-12  # mm², (1 nm)² per horizon point
MIN_STEP = 1e-6  # mm, reference standstill (merged into one vertex)


# ------------------------------------------------------------------ geometry
def fkt(machine, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of joint rows [..., 5] (mm, deg) -> workpiece C_L and
    unit tool axis u, each [..., 3]: C_L = (R_x(A)R_z(C))ᵀ(G − L e_z − P) − W,
    u = (sin A sin C, sin A cos C, cos A)."""
    kin = machine.data["kinematics"]
    piv = np.asarray(kin["pivot"], dtype=np.float64)
    w0 = np.asarray(kin["workpiece_origin"], dtype=np.float64)
    a = np.radians(q[..., 3])
    c = np.radians(q[..., 4])
    sa, ca, sc, cc = np.sin(a), np.cos(a), np.sin(c), np.cos(c)
    rx = q[..., 0] - piv[0]
    ry = q[..., 1] - piv[1]
    rz = q[..., 2] - kin["tool_length"] - piv[2]
    # rows of R = R_x(A)R_z(C): [cc, -sc, 0], [ca sc, ca cc, -sa], [sa sc, sa cc, ca]; Rᵀ·rel
    cl = np.stack(
        [
            cc * rx + ca * sc * ry + sa * sc * rz - w0[0],
            -sc * rx + ca * cc * ry + sa * cc * rz - w0[1],
            -sa * ry + ca * rz - w0[2],
        ],
        axis=-1,
    )
    u = np.stack([sa * sc, sa * cc, ca], axis=-1)
    return cl, u


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _nlerp_exact(a: np.ndarray, b: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Normalised linear interpolation, the end values themselves at λ = 0, 1."""
    lam = lam[..., None]
    mid = _unit(a + lam * (b - a))
    return np.where(lam <= 0.0, a, np.where(lam >= 1.0, b, mid))


class ContourNumpy:
    """ε_C of actual joint points against the reference path (see the module docstring)."""

    def __init__(
        self,
        machine,
        q_ref: np.ndarray,
        contacts: Mapping[str, np.ndarray],
        tool,
        tilt_deg: float,
        yaw_deg: float,
        window: int,
    ):
        self.machine = machine
        cl, _ = fkt(machine, q_ref)
        # polyline vertices: samples that moved at least MIN_STEP from the last vertex
        first, vos = [0], [0]
        for k in range(1, len(cl)):
            if np.linalg.norm(cl[k] - cl[first[-1]]) >= MIN_STEP:
                first.append(k)
            vos.append(len(first) - 1)
        first = np.asarray(first)
        self.vertex_of_sample = np.asarray(vos)
        self.cl = cl[first]
        self.cc = np.asarray(contacts["cc"])[first]
        self.n = np.asarray(contacts["n"])[first]
        self.f = np.asarray(contacts["f"])[first]

        def segs(p):
            d = np.diff(p, axis=0)
            l2 = np.einsum("ij,ij->i", d, d)
            return d, np.where(l2 > 1e-24, 1.0 / np.where(l2 > 1e-24, l2, 1.0), 0.0)

        self.cl_d, self.cl_il2 = segs(self.cl)
        self.cc_d, self.cc_il2 = segs(self.cc)
        self.cl_len = np.linalg.norm(self.cl_d, axis=1)
        self.window = window
        self.r = tool.r if tool.kind != "flat" else 0.0
        self.radial = {"ball": 0.0, "toric": tool.R - tool.r, "flat": tool.R}[tool.kind]
        t, y = math.radians(tilt_deg), math.radians(yaw_deg)
        psi = math.atan2(-math.sin(t) * math.sin(y), math.cos(t))
        self.psi_c, self.psi_s = math.cos(psi), math.sin(psi)

    def window_segments(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment range [lo, hi] of the reference window (2.21)-(2.22) of samples k."""
        ns = len(self.vertex_of_sample)
        nseg = len(self.cl) - 1
        k = np.minimum(k, ns - 1)
        lo = np.minimum(self.vertex_of_sample[np.maximum(k - self.window, 0)], nseg - 1)
        hi = np.clip(self.vertex_of_sample[np.minimum(k + self.window, ns - 1)] - 1, lo, nseg - 1)
        return lo, hi

    @staticmethod
    def _closest(p, pts, d, il2, s0, s1, inside):
        """Closest segment (first of equals) of p [..., L, 3] among s0..s1 where `inside` [L, S]."""
        w = p[..., :, None, :] - pts[None, s0 : s1 + 1]
        lam = np.clip(np.einsum("...sk,sk->...s", w, d[s0 : s1 + 1]) * il2[s0 : s1 + 1], 0.0, 1.0)
        e = w - lam[..., None] * d[s0 : s1 + 1]
        d2 = np.where(inside, np.einsum("...k,...k->...", e, e), np.inf)
        j = np.argmin(d2, axis=-1)
        take = lambda a: np.take_along_axis(a, j[..., None], axis=-1)[..., 0]  # noqa: E731
        lam_j = take(lam)
        e_j = np.take_along_axis(e, j[..., None, None], axis=-2)[..., 0, :]
        return j + s0, lam_j, e_j

    def eps(self, k: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Signed ε_C (mm) of joint points q [..., L, 5] at sample indices k [L]."""
        cl, u = fkt(self.machine, q)
        lo, hi = self.window_segments(k)
        s0, s1 = int(lo.min()), int(hi.max())
        idx = np.arange(s0, s1 + 1)
        inside = (idx[None, :] >= lo[:, None]) & (idx[None, :] <= hi[:, None])
        jl, laml, _ = self._closest(cl, self.cl, self.cl_d, self.cl_il2, s0, s1, inside)
        # the feed is the vertex's own within MIN_STEP of a vertex, linear in between
        ln = self.cl_len[jl]
        lam_f = np.where(
            ln > 2 * MIN_STEP,
            np.clip((laml * ln - MIN_STEP) / np.where(ln > 2 * MIN_STEP, ln - 2 * MIN_STEP, 1.0), 0.0, 1.0),
            np.where(laml < 0.5, 0.0, 1.0),
        )
        f = _nlerp_exact(self.f[jl], self.f[jl + 1], lam_f)
        # (1.16)/(1.17): n ⊥ f, the projection of u on the plane normal to f turned by ψ
        p = _unit(u - np.einsum("...k,...k->...", u, f)[..., None] * f)
        n = p if self.psi_s == 0.0 else self.psi_c * p - self.psi_s * np.cross(f, p)
        # (1.9): C_C = C_L − r(n − u) − (R − r) v
        cc = cl - self.r * (n - u)
        if self.radial > 0.0:
            cc = cc - self.radial * _unit(n - np.einsum("...k,...k->...", n, u)[..., None] * u)
        jc, lamc, ec = self._closest(cc, self.cc, self.cc_d, self.cc_il2, s0, s1, inside)
        nf = self.n[jc] + lamc[..., None] * (self.n[jc + 1] - self.n[jc])
        dist = np.linalg.norm(ec, axis=-1)
        return np.where(np.einsum("...k,...k->...", nf, ec) < 0.0, -dist, dist)


# ---------------------------------------------------------------- candidates
def gain_offsets(k_now: float, lo: float, hi: float, p0: int, t0: float) -> list[float]:
    """U_a of (2.51): [−mδ, …, 0, …, nδ], δ = T0 (K^max − K^min)/(p0 − 1) (2.56),
    n = ⌊(p0 − 1)(K^max − K^k)/(K^max − K^min)⌋ (2.57), m = p0 − 1 − n (2.58);
    an offset beyond the range is set to the range end (2.54), duplicates dropped."""
    width = hi - lo
    if width <= 0:
        return [0.0]
    delta = t0 * width / (p0 - 1)
    # the 1e-9 keeps K^k = K^max − δ from flooring to n − 1 by rounding
    n = min(max(math.floor((p0 - 1) * (hi - k_now) / width + 1e-9), 0), p0 - 1)
    m = p0 - 1 - n
    out = (
        [max(-(m - j) * delta, lo - k_now) for j in range(m)]
        + [0.0]
        + [min(j * delta, hi - k_now) for j in range(1, n + 1)]
    )
    dedup = [out[0]]
    for v in out[1:]:
        if abs(v - dedup[-1]) >= 1e-12:
            dedup.append(v)
    return dedup


def utilisation(
    x_hist: Sequence[float],
    x: np.ndarray,
    stats: np.ndarray,
    te: float,
    v_max: float,
    a_max: float,
    j_max: float,
    di_max: float,
) -> np.ndarray:
    """Worst v, a, j, |I|, |ΔI| utilisations (1 = at the limit) of positions x
    following the history [x_{k−2}, x_{k−1}, x_k], by (2.30) and (2.36)-(2.38)."""
    p = np.concatenate([np.asarray(x_hist, dtype=np.float64), x])
    d1 = p[3:] - p[2:-1]
    d2 = p[3:] - 2.0 * p[2:-1] + p[1:-2]
    d3 = p[3:] - 3.0 * p[2:-1] + 3.0 * p[1:-2] - p[:-3]
    return np.array(
        [
            np.abs(d1).max() / (v_max * te),
            np.abs(d2).max() / (a_max * te * te),
            np.abs(d3).max() / (j_max * te**3),
            stats[:, 2].max(),
            stats[:, 1].max() / di_max,
        ]
    )


def choose(costs: np.ndarray, changes: np.ndarray, atol: float) -> int:
    """Lowest cost within the tie tolerance → smallest change → first index."""
    jmin = costs.min()
    tol = TIE_RTOL * abs(jmin) + max(atol, np.finfo(float).tiny)
    best = -1
    for i in np.flatnonzero(costs - jmin <= tol):
        if best < 0 or changes[i] < changes[best] - 1e-12:
            best = int(i)
    return best


# -------------------------------------------------------------------- search
@dataclass
class ReferenceResult:
    kf: dict[str, np.ndarray]
    x: dict[str, np.ndarray]
    decisions: int
    infeasible_hold_instants: int
    total_cost: float
    time_drive_s: float = 0.0
    time_contour_s: float = 0.0
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)


def oga_b2(
    machine,
    q: np.ndarray,
    contour: ContourNumpy,
    axes: Sequence[str],
    kp0: Mapping[str, float],
    kf0: Mapping[str, float],
    p0: int = 5,
    t0: float = 0.001,
    horizon: int = 25,
    lambda_f: float = 0.0,
    friction: bool = True,
    max_decisions: int | None = None,
) -> ReferenceResult:
    """OGA(b2) on joint setpoints q (N, 5): K^F of every axis in `axes` tuned,
    K^P held at `kp0`, K^global = 1. Returns the K^F schedules (one value per
    sample) and the actual positions. `max_decisions` stops early (timing)."""
    te = machine.te
    n = len(q)
    last = n - 1
    if max_decisions is not None:
        last = min(last, max_decisions)
    drives = {a: ReferenceDrive(machine, a, te, friction=friction) for a in axes}
    col = {a: AXES.index(a) for a in axes}
    lims = {a: (*machine.limits_internal(a), machine.current_increment_limit(a)) for a in axes}
    ranges = {a: machine.kf_range(a) for a in axes}
    state = {a: drives[a].rest_state(q[0, col[a]]) for a in axes}
    hist = {a: [q[0, col[a]]] * 3 for a in axes}
    now = {a: float(kf0[a]) for a in axes}
    sched = {a: [] for a in axes}
    xs = {a: [q[0, col[a]]] for a in axes}
    res = ReferenceResult({}, {}, 0, 0, 0.0)
    t_start = time.perf_counter()
    for k in range(last):
        length = min(horizon, n - 1 - k)
        t_d = time.perf_counter()
        per_axis = []
        hold_infeasible = False
        for a in axes:
            offs = gain_offsets(now[a], *ranges[a], p0, t0)
            xr = q[k : k + length, col[a]]
            trials = []
            for off in offs:
                st = state[a]
                pos = np.empty(length)
                stats = np.empty((length, 3))
                first = None
                for i in range(length):
                    st, s = drives[a].step(st, xr[i], kp0[a], now[a] + off, 1.0)
                    pos[i] = st[0]
                    stats[i] = s
                    if i == 0:
                        first = st
                trials.append((off, pos, utilisation(hist[a], pos, stats, te, *lims[a]), first))
            hold = next(t for t in trials if t[0] == 0.0)
            hold_infeasible |= bool(hold[2].max() > 1.0)
            cap = np.maximum(hold[2], 1.0) * (1.0 + TIE_RTOL)
            per_axis.append([t for t in trials if np.all(t[2] <= cap)])
        res.time_drive_s += time.perf_counter() - t_d
        t_c = time.perf_counter()
        combos = list(itertools.product(*per_axis))
        pts = np.broadcast_to(q[k + 1 : k + 1 + length], (len(combos), length, 5)).copy()
        for ai, a in enumerate(axes):
            pts[:, :, col[a]] = np.stack([c[ai][1] for c in combos])
        eps = contour.eps(np.arange(k + 1, k + 1 + length), pts)
        dk2 = np.array([sum(t[0] ** 2 for t in c) for c in combos])
        costs = lambda_f * dk2 + np.sum(eps * eps, axis=1)
        changes = np.array([sum(abs(t[0]) for t in c) for c in combos])
        best = choose(costs, changes, TIE_ATOL_PER_POINT * length)
        res.time_contour_s += time.perf_counter() - t_c
        res.total_cost += float(costs[best])
        res.decisions += 1
        res.infeasible_hold_instants += int(hold_infeasible)
        for ai, a in enumerate(axes):
            off, pos, _, first = combos[best][ai]
            now[a] = now[a] + off
            sched[a].append(now[a])
            state[a] = first
            xs[a].append(first[0])
            hist[a] = [hist[a][1], hist[a][2], first[0]]
    res.wall_s = time.perf_counter() - t_start
    for a in axes:
        s = sched[a] + [sched[a][-1] if sched[a] else float(kf0[a])]
        res.kf[a] = np.asarray(s)
        res.x[a] = np.asarray(xs[a])
    return res


def from_setpoints(machine, setpoints, tool, tilt_deg: float = 5.0, yaw_deg: float = 0.0, estimator: str = "exact"):
    """The joint array and the NumPy contour evaluator for planned setpoints,
    with the same reference options as oga_rs.search (merged standstill, window (2.22))."""
    from oga_rs import Setpoints, search
    from oga_rs.contour import default_window

    # every sample cuts here: the NumPy evaluator has no cutting mask
    sp = Setpoints.of(setpoints.drop("motion", strict=False), machine.axes)
    q = sp.q
    ref = search._reference(machine, sp, tool, tilt_deg, yaw_deg, estimator)
    contour = ContourNumpy(machine, q, ref.contacts(), tool, tilt_deg, yaw_deg, default_window(machine.te))
    if len(contour.cl) != ref.n_vertices:
        raise RuntimeError(
            f"reference polyline differs from the core's: {len(contour.cl)} vs {ref.n_vertices} vertices"
        )
    return q, contour
