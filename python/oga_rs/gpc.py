"""Generalized predictive control of the position loop in RST form (thesis Ch.4 §3).

Model (4.6), CARIMA: A(q⁻¹) y(t) = B(q⁻¹) u(t−1) + C(q⁻¹) ξ(t)/Δ with
Δ = 1 − q⁻¹; cost (4.7) over N1…N2 with Nu moves and weight λ; the
receding-horizon law is the RST controller (4.9)

    S(q⁻¹) u(t) = −R(q⁻¹) y(t) + T(q) w(t).

Polynomials are coefficient arrays in q⁻¹ (``p[i]`` multiplies q⁻ⁱ); ``b`` is
B as in A y(t) = B u(t−1), so (4.10) gives ``b = [0.000224, -0.0001933]``.
``RST.s`` is the whole left-hand polynomial (printed Δ(q⁻¹)S(q⁻¹) in (4.11));
``RST.t[i]`` multiplies q^(t_first_power + i) (lowest power first; −1 for
(4.11)).

When C has the root q = 1 (Table 4.5), the common factor (1 − q⁻¹) of R, S and
T is cancelled: the controller has no integral action, as the thesis wants
(static friction makes an integral GPC oscillate), and the polynomials equal
those of a plain CARMA prediction with C′ = C/(1 − q⁻¹).

Margins (Fig 4.16/4.17) are those of the loop broken at the plant input,
where K^global of Fig 4.15 multiplies the controller output:
L = K^global·R·q⁻¹B/(S·A) (identical to breaking at the plant output for this
SISO loop; T is outside the loop).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from . import _core
from .linear import MaxGain, _arr, _float, _int, max_gain

__all__ = [
    "BestLambda",
    "EQ_4_10",
    "RST",
    "RSTMargins",
    "TABLE_4_5",
    "THESIS_LAMBDA_GRID",
    "best_lambda",
    "design",
    "design_table_4_5",
    "global_gain_range",
    "lambda_sweep",
    "loop",
    "margins",
    "max_global_gain",
    "simulate",
    "simulate_nonlinear",
    "step",
]

F64 = npt.NDArray[np.float64]

#: λ grid of Ch.4 §3.3.2: [0.0001 : 0.0001 : 0.01].
THESIS_LAMBDA_GRID: F64 = np.round(np.arange(1, 101) * 1e-4, 12)

#: Y position open loop at Te = 1 ms, (4.10): A y(t) = B u(t−1), u in mm/s, y in mm
#: (also fixtures/expected/linear_models.json, eq_4_10).
EQ_4_10 = {"a": (1.0, -2.729, 2.444, -0.6697, -0.04502), "b": (0.000224, -0.0001933), "dt": 0.001}

#: GPC parameters of Table 4.5 (C = (1 − q⁻¹)(1 − 0.8 q⁻¹)(1 − 0.9 q⁻¹), λ*_Y, λ*_Z).
TABLE_4_5 = {
    "n1": 1,
    "n2": 12,
    "nu": 1,
    "c_factors": ((1.0, -1.0), (1.0, -0.8), (1.0, -0.9)),
    "lam": {"Y": 0.0002, "Z": 0.001},
}


@dataclass(frozen=True, eq=False)
class RST:
    """A two-degree-of-freedom controller S u(t) = −R y(t) + T(q) w(t).

    ``r``, ``s``: coefficients in q⁻¹ (``s[0] = 1``; ``s`` is the printed
    Δ(q⁻¹)S(q⁻¹) of (4.11)); ``t``: coefficients of q^t_first_power, …, lowest
    power first; ``k``: the GPC gains k_j, j = N1…N2; ``delta_cancelled``: how
    many common (1 − q⁻¹) factors were cancelled (1 when C has a root at 1);
    ``params``: the design parameters.
    """

    r: F64
    s: F64
    t: F64
    t_first_power: int
    k: F64 = field(default_factory=lambda: np.zeros(0))
    delta_cancelled: int = 0
    params: dict = field(default_factory=dict)

    def static_gains(self) -> tuple[float, float]:
        """(R(1), T(1)); equal for zero static error on a plant with an integrator."""
        return float(np.sum(self.r)), float(np.sum(self.t))

    def t_powers(self) -> npt.NDArray[np.int64]:
        """The power of q multiplying each coefficient of ``t``."""
        return self.t_first_power + np.arange(self.t.size)

    def _core_args(self) -> tuple[F64, F64, F64, int]:
        return (_arr(self.r, "rst.r"), _arr(self.s, "rst.s"), _arr(self.t, "rst.t"), int(self.t_first_power))


class RSTMargins(NamedTuple):
    """Margins of the RST loop (see :class:`oga_rs.linear.Margins`) and
    whether the closed loop A·S + K^global·q⁻¹B·R is stable."""

    gm_db: float
    pm_deg: float
    w_gm: float
    w_pm: float
    stable: bool


def design(a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike, n1: int, n2: int, nu: int, lam: float) -> RST:
    """GPC synthesis (4.6)–(4.9): the RST controller for the CARIMA model (a, b, c).

    Horizons 1 ≤ N1 ≤ N2 and 1 ≤ Nu ≤ N2, weight λ ≥ 0. ``ValueError`` for
    empty/non-finite/improper (a[0] = 0) or unstable models (poles outside the
    unit circle other than an integrator at z = 1), C with a root outside the
    unit circle, or bad horizons/λ. Table 4.5 on (4.10) reproduces (4.11).
    """
    a_, b_, c_ = _arr(a, "a"), _arr(b, "b"), _arr(c, "c")
    n1_, n2_, nu_ = _int(n1, "n1", 1), _int(n2, "n2", 1), _int(nu, "nu", 1)
    lam_ = _float(lam, "lam")
    r, s, t, tfp, k, dc = _core.gpc_design(a_, b_, c_, n1_, n2_, nu_, lam_)
    return RST(r, s, t, int(tfp), k, int(dc), dict(a=a_, b=b_, c=c_, n1=n1_, n2=n2_, nu=nu_, lam=lam_))


def loop(rst: RST, a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[F64, F64]:
    """Open loop broken at the plant input: (num, den) of R·q⁻¹B/(S·A).

    Feed it to :func:`oga_rs.linear.margin` / :func:`~oga_rs.linear.nichols`
    for the Black–Nichols plots of Fig 4.17.
    """
    return _core.gpc_loop_tf(*rst._core_args(), _arr(a, "a"), _arr(b, "b"))


def margins(rst: RST, a: npt.ArrayLike, b: npt.ArrayLike, dt: float, k_global: float = 1.0) -> RSTMargins:
    """Margins of the RST loop with the global gain K^global (Fig 4.16/4.17)."""
    return RSTMargins(
        *_core.gpc_margins(
            *rst._core_args(), _arr(a, "a"), _arr(b, "b"), _float(dt, "dt"), _float(k_global, "k_global")
        )
    )


def max_global_gain(
    rst: RST,
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    dt: float,
    gm_db: float = 15.0,
    pm_deg: float = 70.0,
    step: float = 0.01,
) -> MaxGain:
    """Largest K^global on a grid keeping the RST loop within (2.28) (Ch.4 §3.2, constraint (1))."""
    num, den = loop(rst, a, b)
    return max_gain(num, den, dt, gm_db=gm_db, pm_deg=pm_deg, scale=1.0, step=step)


def simulate(
    rst: RST,
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    w: npt.ArrayLike,
    *,
    k_global: float = 1.0,
    d_in: npt.ArrayLike | None = None,
) -> tuple[F64, F64]:
    """Linear closed-loop simulation of the RST loop on A y = B u(t−1), from rest.

    ``w``: setpoint samples for t = 0…n−1 (0 before, held at its last value
    after, for the look-ahead of T(q) — pad leading zeros to see the
    anticipation). The plant input is K^global·u(t) + d_in(t). Returns
    (y, u) with u the controller output.
    """
    d = None if d_in is None else _arr(d_in, "d_in")
    return _core.gpc_simulate(
        *rst._core_args(), _arr(a, "a"), _arr(b, "b"), _arr(w, "w"), _float(k_global, "k_global"), d
    )


def step(rst: RST, a: npt.ArrayLike, b: npt.ArrayLike, n: int, *, k_global: float = 1.0) -> tuple[F64, F64]:
    """Unit-step response (y, u) of the RST loop, n samples."""
    return simulate(rst, a, b, np.ones(_int(n, "n")), k_global=k_global)


def lambda_sweep(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    c: npt.ArrayLike,
    n1: int,
    n2: int,
    nu: int,
    lams: npt.ArrayLike | None = None,
    dt: float = 0.001,
):
    """Designs the GPC for each λ (default :data:`THESIS_LAMBDA_GRID`) and
    returns a Polars DataFrame ``lam, gm_db, pm_deg, w_gm, w_pm, stable, r1, t1``
    (margins of the RST loop at K^global = 1; NaN when S is unstable).

    The best λ of Ch.4 §3.3.2 is chosen by contour error on the nonlinear drive:
    :func:`best_lambda`.
    """
    import polars as pl

    lam_arr = THESIS_LAMBDA_GRID if lams is None else _arr(lams, "lams")
    cols = _core.gpc_lambda_sweep(
        _arr(a, "a"),
        _arr(b, "b"),
        _arr(c, "c"),
        _int(n1, "n1", 1),
        _int(n2, "n2", 1),
        _int(nu, "nu", 1),
        lam_arr,
        _float(dt, "dt"),
    )
    names = ["lam", "gm_db", "pm_deg", "w_gm", "w_pm", "stable", "r1", "t1"]
    return pl.DataFrame(dict(zip(names, cols)))


def design_table_4_5(
    axes=("Y", "Z"), lam=None, a=None, b=None, *, n1=None, n2=None, nu=None, c_factors=None
) -> dict[str, RST]:
    """The RST controllers of the thesis's GPC experiment (Ch.4 §3.3.2): model
    (4.10) with its rounded A corrected to an exact integrator
    (:func:`oga_rs.linear.force_integrator`, so that R(1) = T(1)), Table 4.5's
    horizons, C and λ* per axis. ``lam`` (mapping axis → λ or one number), ``a``,
    ``b`` (another model, e.g. identified at another Te; used as given) and the
    horizon / C arguments override the thesis's values. Returns ``{axis: RST}``."""
    from collections.abc import Mapping
    from functools import reduce

    from .linear import force_integrator

    lam_map = dict(TABLE_4_5["lam"])
    if lam is not None:
        lam_map.update(lam if isinstance(lam, Mapping) else {ax: float(lam) for ax in axes})
    lacking = [ax for ax in axes if ax not in lam_map]
    if lacking:
        raise ValueError(f"`lam`: no λ for axis/axes {lacking} (Table 4.5 gives Y and Z)")
    a_ = force_integrator(np.asarray(EQ_4_10["a"]), "ls") if a is None else _arr(a, "a")
    b_ = np.asarray(EQ_4_10["b"], dtype=np.float64) if b is None else _arr(b, "b")
    c = reduce(np.convolve, [np.asarray(f, dtype=np.float64) for f in (c_factors or TABLE_4_5["c_factors"])])
    h = {k: (TABLE_4_5[k] if v is None else v) for k, v in (("n1", n1), ("n2", n2), ("nu", nu))}
    return {ax: design(a_, b_, c, h["n1"], h["n2"], h["nu"], lam_map[ax]) for ax in axes}


def rst_laws(rst, axes) -> dict[str, tuple[F64, F64, F64, int]]:
    """``{axis: (r, s, t, t_first_power)}`` from one :class:`RST` or a mapping
    axis → RST, validated (``ValueError`` naming the axis and polynomial)."""
    from collections.abc import Mapping

    if isinstance(rst, Mapping):
        unknown = set(rst) - set(axes)
        if unknown:
            raise ValueError(f"`rst` names axes that are not simulated: {sorted(unknown)}")
        lacking = [a for a in axes if a not in rst]
        if lacking:
            raise ValueError(f"`rst` has no controller for axis/axes {lacking}")
        laws = {a: rst[a] for a in axes}
    else:
        laws = {a: rst for a in axes}
    out = {}
    for a, law in laws.items():
        if not isinstance(law, RST):
            raise ValueError(f"`rst` for axis {a} must be an oga_rs.gpc.RST, got {type(law).__name__}")
        r, s_, t_, tfp = (
            np.asarray(law.r, dtype=np.float64).ravel(),
            np.asarray(law.s, dtype=np.float64).ravel(),
            np.asarray(law.t, dtype=np.float64).ravel(),
            int(law.t_first_power),
        )
        for name, p in (("r", r), ("s", s_), ("t", t_)):
            if p.size == 0:
                raise ValueError(f"`rst.{name}` for axis {a}: polynomial is empty")
            if not np.all(np.isfinite(p)):
                raise ValueError(
                    f"`rst.{name}` for axis {a}: coefficient {int(np.flatnonzero(~np.isfinite(p))[0])} is not finite"
                )
        if s_[0] == 0.0:
            raise ValueError(f"`rst.s` for axis {a}: s[0] = 0, the controller is improper")
        out[a] = (np.ascontiguousarray(r), np.ascontiguousarray(s_), np.ascontiguousarray(t_), tfp)
    return out


def global_gain_range(
    machine,
    setpoints,
    rst,
    axes=("Y", "Z"),
    kglobal_min: float = 0.9,
    *,
    step: float = 0.01,
    kglobal_limit: float = 3.0,
    gm_db: float = 15.0,
    pm_deg: float = 70.0,
    friction: bool = True,
):
    """Admissible K^global of the RST loop (Ch.4 §3.2, the GPC reading of (4.2)–(4.5)).

    Upper bound = min of (1) the stability bound: the largest K^global on a
    ``step`` grid keeping the RST loop on its design model (``rst.params`` a, b)
    within (2.28) (:func:`max_global_gain`), and (2) the kinematic/current bound:
    the largest constant K^global, scanned upward from 1 by ``step``, whose
    closed-loop response on ``setpoints`` (nonlinear drive, no OGA) respects
    Table 2.2 and (2.33)–(2.38), with the project's relative rule against the
    response at K^global = 1 (stick–slip jerk spikes violate J^max already
    there): per constraint, utilisation ≤ max(1, utilisation at 1). The lower
    bound is ``kglobal_min`` (Table 4.6: 0.9). Returns ``(ranges, table)``:
    ``ranges = {axis: (lo, hi)}`` and a DataFrame ``axis, k_stability,
    binding_stability, k_kinematic, binding_kinematic, lo, hi``.
    """
    from collections.abc import Mapping

    import polars as pl

    from .constraints import KINDS, utilisation

    axes = list(axes)
    laws = rst_laws(rst, axes)
    rst_map = {a: (rst[a] if isinstance(rst, Mapping) else rst) for a in axes}
    if not (step > 0 and np.isfinite(step)):
        raise ValueError(f"`step` must be > 0, got {step}")
    te = float(np.median(np.diff(setpoints["t"].to_numpy())))
    k_stab, b_stab = {}, {}
    for a in axes:
        p = rst_map[a].params
        if "a" not in p or "b" not in p:
            raise ValueError(
                f"`rst` for axis {a} carries no design model (params a, b): pass the K^global range explicitly"
            )
        mg = max_global_gain(rst_map[a], p["a"], p["b"], te, gm_db=gm_db, pm_deg=pm_deg, step=step)
        k_stab[a], b_stab[a] = float(mg.k_max), mg.binding

    def worst(kg: float) -> dict[str, np.ndarray]:
        resp = simulate_nonlinear(machine, setpoints, rst_map, axes=axes, kglobal=kg, friction=friction)
        u = utilisation(machine, resp, axes)
        return {a: np.array([u[f"{a}_{k}_util"].max() for k in KINDS]) for a in axes}

    base = worst(1.0)
    k_kin = {a: 1.0 for a in axes}
    b_kin: dict[str, str | None] = {a: None for a in axes}
    open_axes = set(axes)
    n_steps = int(np.floor((min(kglobal_limit, max(k_stab.values())) - 1.0) / step + 1e-9))
    for j in range(1, n_steps + 1):
        if not open_axes:
            break
        kg = round(1.0 + j * step, 12)
        w = worst(kg)
        for a in sorted(open_axes):
            bad = np.flatnonzero(w[a] > np.maximum(base[a], 1.0) * (1 + 1e-9))
            if bad.size:
                b_kin[a] = KINDS[int(bad[0])]
                open_axes.discard(a)
            elif kg > k_stab[a]:
                open_axes.discard(a)
            else:
                k_kin[a] = kg
    ranges, rows = {}, []
    for a in axes:
        # k_kin is the last admissible value of the scan, which never passes k_stab or kglobal_limit
        hi = min(k_stab[a], k_kin[a])
        lo = min(float(kglobal_min), hi)
        ranges[a] = (lo, hi)
        rows.append(
            {
                "axis": a,
                "k_stability": k_stab[a],
                "binding_stability": b_stab[a],
                "k_kinematic": k_kin[a],
                "binding_kinematic": b_kin[a],
                "lo": lo,
                "hi": hi,
            }
        )
    return ranges, pl.DataFrame(rows)


def simulate_nonlinear(
    machine,
    setpoints,
    rst,
    axes=("Y", "Z"),
    kglobal=1.0,
    friction: bool = True,
    *,
    saturate_current: bool = True,
    gravity: bool = True,
):
    """Nonlinear axis drives with the RST position controller (Fig 4.14, Fig 4.15).

    At each instant k, S(q⁻¹)u(k) = T(q)w(k) − R(q⁻¹)y(k) with w the setpoints
    (T's positive powers of q read future setpoints; held at both ends) and y
    the actual position sampled at Te; the velocity command is
    U(k) = K^global(k)·u(k), then the drive (fine interpolation, velocity and
    current loops, friction) runs to k+1 exactly as in :func:`oga_rs.simulate`.
    Positions enter relative to the first setpoint (the axis starts at rest
    there). u and y are in mm (deg) and mm/s (deg/s), as (4.10) is.

    ``rst``: one :class:`RST` for every axis, or a mapping ``{"Y": rst_y, "Z": rst_z}``.
    ``kglobal``: a number, or a mapping axis → number / per-sample schedule.

    Returns a DataFrame with the columns of :func:`oga_rs.simulate`; ``kp_a``
    and ``kf_a`` are NaN (no P + FFW gains), ``kg_a`` the global gain.
    ``ValueError`` for empty/non-finite polynomials or s[0] = 0.
    """
    from .machine import AXES
    from .simulation import _gain_arrays, response_frame, setpoint_arrays

    axes, t, te, refs = setpoint_arrays(setpoints, axes)
    n = t.size
    args = rst_laws(rst, axes)
    kgs = _gain_arrays(kglobal, "kglobal", axes, n, {a: 1.0 for a in AXES})
    results = _core.simulate_axes_rst(
        machine._core,
        te,
        axes,
        [refs[a] for a in axes],
        [args[a][0] for a in axes],
        [args[a][1] for a in axes],
        [args[a][2] for a in axes],
        [args[a][3] for a in axes],
        [kgs[a] for a in axes],
        friction=bool(friction),
        saturate_current=bool(saturate_current),
        gravity=bool(gravity),
    )
    nan = {a: np.full(n, np.nan) for a in axes}  # no P + FFW gains in an RST loop
    return response_frame(setpoints, t, refs, axes, results, nan, nan, kgs)


# The λ search of Ch.4 §3.3.2 lives in its own module; exported here with the rest of GPC.
from .gpc_lambda import BestLambda, best_lambda  # noqa: E402
