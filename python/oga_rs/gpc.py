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

from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import product
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _core
from .constraints import KINDS, reversal_instants, utilisation
from .linear import _DOCS as _LINEAR_DOCS
from .linear import MaxGain, _arr, _float, _int, max_gain
from .setpoints import Setpoints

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

#: Parameter descriptions shared by the functions below (``%(rst_plant)s`` etc. in their docstrings).
_DOCS = _LINEAR_DOCS.with_blocks(
    plant="""
        a, b : array_like
            The CARIMA/plant model A(q⁻¹) y = B(q⁻¹) u(t−1), coefficients in q⁻¹
            (y in mm or deg, u the velocity command in mm/s or deg/s, as (4.10)).
    """,
    rst_plant="""
        rst : RST
            The controller.
        %(plant)s
    """,
    margin_bounds="""
        gm_db : float
            Required gain margin, dB.
        pm_deg : float
            Required phase margin, deg.
    """,
)

#: λ grid of Ch.4 §3.3.2: [0.0001 : 0.0001 : 0.01].
THESIS_LAMBDA_GRID: F64 = np.round(np.arange(1, 101) * 1e-4, 12)  # pyright: ignore[reportAssignmentType]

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

    Attributes
    ----------
    r, s : numpy.ndarray
        Coefficients in q⁻¹ (``s[0] = 1``; ``s`` is the printed Δ(q⁻¹)S(q⁻¹) of (4.11)).
    t : numpy.ndarray
        Coefficients of q^t_first_power, …, lowest power first.
    t_first_power : int
        The power of q of ``t[0]`` (negative: T reads future setpoints).
    k : numpy.ndarray
        The GPC gains k_j, j = N1…N2.
    delta_cancelled : int
        How many common (1 − q⁻¹) factors were cancelled (1 when C has a root at 1).
    params : dict
        The design parameters (a, b, c, n1, n2, nu, lam).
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
    """Margins of the RST loop and the stability of its closed loop.

    Attributes
    ----------
    gm_db : float
        Gain margin, dB.
    pm_deg : float
        Phase margin, deg.
    w_gm, w_pm : float
        Phase / gain crossover frequencies, rad/s.
    stable : bool
        Whether A·S + K^global·q⁻¹B·R is stable.
    """

    gm_db: float
    pm_deg: float
    w_gm: float
    w_pm: float
    stable: bool


def _design_spec(a, b, c, n1, n2, nu) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int, int]:
    """A GPC design problem as the core takes it (one tuple, as :meth:`RST._core_args`)."""
    return _arr(a, "a"), _arr(b, "b"), _arr(c, "c"), _int(n1, "n1", 1), _int(n2, "n2", 1), _int(nu, "nu", 1)


@_DOCS
def design(a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike, n1: int, n2: int, nu: int, lam: float) -> RST:
    """GPC synthesis (4.6)–(4.9): the RST controller for the CARIMA model (a, b, c).

    ``ValueError`` for empty/non-finite/improper (a[0] = 0) or unstable models
    (poles outside the unit circle other than an integrator at z = 1), C with a
    root outside the unit circle, or bad horizons/λ. Table 4.5 on (4.10)
    reproduces (4.11).

    Parameters
    ----------
    %(plant)s
    c : array_like
        The noise polynomial C(q⁻¹), coefficients in q⁻¹.
    n1, n2 : int
        Prediction horizons, 1 ≤ N1 ≤ N2, samples.
    nu : int
        Control horizon, 1 ≤ Nu ≤ N2, samples.
    lam : float
        Control weight λ ≥ 0 of (4.7): weight of Δu² against the error² (s² with
        y in mm and u in mm/s).

    Returns
    -------
    RST
        The controller.
    """
    spec = _design_spec(a, b, c, n1, n2, nu)
    a_, b_, c_, n1_, n2_, nu_ = spec
    lam_ = _float(lam, "lam")
    r, s, t, tfp, k, dc = _core.gpc_design(spec, lam_)
    return RST(r, s, t, int(tfp), k, int(dc), dict(a=a_, b=b_, c=c_, n1=n1_, n2=n2_, nu=nu_, lam=lam_))


@_DOCS
def loop(rst: RST, a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[F64, F64]:
    """Open loop broken at the plant input: (num, den) of R·q⁻¹B/(S·A).

    Feed it to :func:`oga_rs.linear.margin` / :func:`~oga_rs.linear.nichols`
    for the Black–Nichols plots of Fig 4.17.

    Parameters
    ----------
    %(rst_plant)s

    Returns
    -------
    num, den : numpy.ndarray
        The open loop, coefficients in q⁻¹ (unitless loop gain).
    """
    return _core.gpc_loop_tf(rst._core_args(), _arr(a, "a"), _arr(b, "b"))


@_DOCS
def margins(rst: RST, a: npt.ArrayLike, b: npt.ArrayLike, dt: float, k_global: float = 1.0) -> RSTMargins:
    """Margins of the RST loop with the global gain K^global (Fig 4.16/4.17).

    Parameters
    ----------
    %(rst_plant)s
    %(dt)s
    k_global : float
        K^global multiplying the controller output (unitless).

    Returns
    -------
    RSTMargins
        Gain margin (dB), phase margin (deg), crossover frequencies (rad/s), closed-loop stability.
    """
    return RSTMargins(
        *_core.gpc_margins(rst._core_args(), _arr(a, "a"), _arr(b, "b"), _float(dt, "dt"), _float(k_global, "k_global"))
    )


@_DOCS
def max_global_gain(
    rst: RST,
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    dt: float,
    gm_db: float = 15.0,
    pm_deg: float = 70.0,
    step: float = 0.01,
) -> MaxGain:
    """Largest K^global on a grid keeping the RST loop within (2.28) (Ch.4 §3.2, constraint (1)).

    Parameters
    ----------
    %(rst_plant)s
    %(dt)s
    %(margin_bounds)s
    step : float
        Grid step of K^global (unitless).

    Returns
    -------
    MaxGain
        ``k_max`` (K^global on the grid, unitless), the exact bound and the margins there.
    """
    num, den = loop(rst, a, b)
    return max_gain(num, den, dt, gm_db=gm_db, pm_deg=pm_deg, scale=1.0, step=step)


@_DOCS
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

    Parameters
    ----------
    %(rst_plant)s
    w : array_like
        Setpoint samples for t = 0…n−1, mm or deg (0 before, held at its last
        value after, for the look-ahead of T(q): pad leading zeros to see the
        anticipation).
    k_global : float
        K^global; the plant input is K^global·u(t) + d_in(t).
    d_in : array_like, optional
        Input disturbance samples, unit of u (mm/s or deg/s).

    Returns
    -------
    y, u : numpy.ndarray
        Plant output (mm or deg) and controller output (mm/s or deg/s), n samples.
    """
    d = None if d_in is None else _arr(d_in, "d_in")
    return _core.gpc_simulate(
        rst._core_args(), _arr(a, "a"), _arr(b, "b"), _arr(w, "w"), _float(k_global, "k_global"), d
    )


@_DOCS
def step(rst: RST, a: npt.ArrayLike, b: npt.ArrayLike, n: int, *, k_global: float = 1.0) -> tuple[F64, F64]:
    """Unit-step response of the RST loop.

    Parameters
    ----------
    %(rst_plant)s
    n : int
        Number of samples.
    k_global : float
        K^global (unitless).

    Returns
    -------
    y, u : numpy.ndarray
        Output and controller output for a unit setpoint step, n samples.
    """
    return simulate(rst, a, b, np.ones(_int(n, "n")), k_global=k_global)


@_DOCS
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
    """The GPC designed for each λ, with the margins of its loop at K^global = 1.

    The best λ of Ch.4 §3.3.2 is chosen by contour error on the nonlinear
    drive: :func:`best_lambda`.

    Parameters
    ----------
    %(plant)s
    c : array_like
        C(q⁻¹), coefficients in q⁻¹.
    n1, n2, nu : int
        Horizons, samples.
    lams : array_like, optional
        The λ values (default :data:`THESIS_LAMBDA_GRID`).
    %(dt)s

    Returns
    -------
    polars.DataFrame
        ``lam, gm_db (dB), pm_deg (deg), w_gm, w_pm (rad/s), stable, r1, t1``
        (NaN margins when S is unstable).
    """
    import polars as pl

    lam_arr = THESIS_LAMBDA_GRID if lams is None else _arr(lams, "lams")
    cols = _core.gpc_lambda_sweep(_design_spec(a, b, c, n1, n2, nu), lam_arr, _float(dt, "dt"))
    names = ["lam", "gm_db", "pm_deg", "w_gm", "w_pm", "stable", "r1", "t1"]
    return pl.DataFrame(dict(zip(names, cols)))


def design_table_4_5(
    axes=("Y", "Z"), lam=None, a=None, b=None, *, n1=None, n2=None, nu=None, c_factors=None
) -> dict[str, RST]:
    """The RST controllers of the thesis's GPC experiment (Ch.4 §3.3.2).

    Model (4.10) with its rounded A corrected to an exact integrator
    (:func:`oga_rs.linear.force_integrator`, so that R(1) = T(1)), Table 4.5's
    horizons, C and λ* per axis; the arguments override the thesis's values.

    Parameters
    ----------
    axes : sequence of str
        Axes to design for.
    lam : float or mapping, optional
        λ for every axis, or axis → λ (Table 4.5 gives Y and Z).
    a, b : array_like, optional
        Another model A y = B u(t−1) (e.g. identified at another Te; used as given).
    n1, n2, nu : int, optional
        Horizons, samples.
    c_factors : sequence of array_like, optional
        C(q⁻¹) as a product of factors in q⁻¹.

    Returns
    -------
    dict of str to RST
        One controller per axis.
    """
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


@_DOCS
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
    within (2.28) (:func:`max_global_gain`), and (2) the kinematic/current
    bound: the largest constant K^global, scanned upward from 1 by ``step``,
    whose closed-loop response on ``setpoints`` (nonlinear drive, no OGA)
    respects Table 2.2 and (2.33)–(2.38), with the project's relative rule
    against the response at K^global = 1 (stick–slip jerk spikes violate J^max
    already there): per constraint, utilisation ≤ max(1, utilisation at 1).

    Parameters
    ----------
    machine : Machine
        The machine (drives and limits).
    setpoints : polars.DataFrame
        Joint setpoints ``t`` (s), ``X, Y, Z`` (mm), ``A, C`` (deg).
    rst : RST or mapping
        One controller for every axis, or axis → RST.
    axes : sequence of str
        The axes under the RST controller.
    kglobal_min : float
        The lower bound (Table 4.6: 0.9), unitless.
    step : float
        Scan step of K^global.
    kglobal_limit : float
        Largest K^global scanned.
    %(margin_bounds)s
    friction : bool
        Friction in the drive model.

    Returns
    -------
    ranges : dict of str to (float, float)
        Axis → (lo, hi) of K^global (unitless).
    table : polars.DataFrame
        ``axis, k_stability, binding_stability, k_kinematic, binding_kinematic, lo, hi``.
    """
    axes = list(axes)
    rst_laws(rst, axes)  # raises ValueError naming a bad axis or polynomial
    rst_map = {a: (rst[a] if isinstance(rst, Mapping) else rst) for a in axes}
    if not (step > 0 and np.isfinite(step)):
        raise ValueError(f"`step` must be > 0, got {step}")
    sp = Setpoints.of(setpoints, machine.axes)
    te = float(np.median(np.diff(sp.t)))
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
        resp = simulate_nonlinear(machine, sp, rst_map, axes=axes, kglobal=kg, friction=friction)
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
    there). ``ValueError`` for empty/non-finite polynomials or s[0] = 0.

    Parameters
    ----------
    machine : Machine
        The machine (drives).
    setpoints : polars.DataFrame
        Joint setpoints ``t`` (s), ``X, Y, Z`` (mm), ``A, C`` (deg).
    rst : RST or mapping
        One controller for every axis, or ``{"Y": rst_y, "Z": rst_z}``.
    axes : sequence of str
        The simulated axes.
    kglobal : float or mapping
        K^global: a number, or axis → number / per-sample schedule (unitless).
    friction : bool
        Coulomb + viscous friction (Table A.1).
    saturate_current : bool
        Current saturation (2.33).
    gravity : bool
        Gravity load of the vertical axis.

    Returns
    -------
    polars.DataFrame
        The columns of :func:`oga_rs.simulate` (positions mm/deg, errors µm/mdeg,
        currents A); ``kp_<axis>`` and ``kf_<axis>`` are NaN (no P + FFW gains),
        ``kg_<axis>`` the global gain.
    """
    from .simulation import _gain_arrays, response_frame, setpoint_arrays

    joints = machine.axes
    axes, t, te, refs = setpoint_arrays(setpoints, axes, joints)
    n = t.size
    args = rst_laws(rst, axes)
    kgs = _gain_arrays(kglobal, "kglobal", axes, n, {a: 1.0 for a in joints}, joints)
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


# ------------------------------------------------------------------ best λ
# Best λ of the GPC reference response (thesis Ch.4 §3.3.2, Table 4.5).
#
# "The reference response of GPC corresponds to the best value of λ in (4.7)
# […] achieved by the same manner as the best fixed gains": λ of each axis on a
# grid (the thesis's [0.0001 : 0.0001 : 0.01]), the pair with the smallest mean
# |ε_C| (3.4) of the *nonlinear* axes under the RST controllers, among the λ
# whose RST loop meets the stability criterion (2.28) and whose response keeps
# the kinematic and current limits (2.29)-(2.38).
#
# As for the best fixed gains (ARCHITECTURE.md), each axis's candidates are
# simulated once (axes are independent) and the per-axis trajectories are
# combined for the contour error; every combination of admissible λ is
# evaluated (exhaustive), ties (relative 1e-9 or 1 nm) to the lowest λ.
#
# Constraints: a λ is inadmissible when its response exceeds a limit away from
# the reversal instants (:func:`oga_rs.constraints.reversal_instants`); the
# stick–slip spikes at reversals, which no controller setting removes, are
# counted and reported, not held against λ (the K^F,max rule).

#: Ties: relative tolerance and absolute one (mm, 1 nm) on the mean |ε_C|, as the searches.
TIE_RTOL, TIE_ATOL = 1e-9, 1e-6


@dataclass(frozen=True)
class BestLambda:
    """Result of :func:`best_lambda`.

    Attributes
    ----------
    lam : dict of str to float
        Best λ per axis.
    rst : dict of str to RST
        Its controllers.
    mean_abs_um : float
        ε̄ (3.4) of the best pair, µm.
    candidates : polars.DataFrame
        Per axis and λ: the margins of the RST loop (dB, deg), whether (2.28) and
        the limits hold (``stable_ok``, ``limits_ok``), the worst utilisation away
        from reversals (``worst_util``) and the number of reversal instants over a
        kinematic limit (``reversal_violations``).
    evaluations : int
        Pairs whose contour error was computed.
    response : polars.DataFrame
        The nonlinear response with the best pair.
    """

    lam: dict[str, float]
    rst: dict[str, RST]
    mean_abs_um: float
    candidates: pl.DataFrame
    evaluations: int
    response: pl.DataFrame


def _mean_abs_um(machine, setpoints, response, tool, tilt_deg, yaw_deg) -> float:
    from .contour import Tool, contour_error, contour_summary

    ce = contour_error(machine, setpoints, response, tool=tool or Tool.ball(5.0), tilt_deg=tilt_deg, yaw_deg=yaw_deg)
    return float(contour_summary(ce)["mean_abs_um"])


@_DOCS
def best_lambda(
    machine,
    setpoints: pl.DataFrame,
    models: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]],
    c: npt.ArrayLike,
    n1: int = 1,
    n2: int = 12,
    nu: int = 1,
    lams: npt.ArrayLike | None = None,
    *,
    tool=None,
    tilt_deg: float = 0.0,
    yaw_deg: float = 0.0,
    gm_db: float = 15.0,
    pm_deg: float = 70.0,
    friction: bool = True,
    max_evaluations: int = 20_000,
) -> BestLambda:
    """Best λ per axis for the GPC reference response (Ch.4 §3.3.2).

    The part is simulated on the nonlinear drives with
    :func:`simulate_nonlinear`, K^global = 1; ε̄ as
    :func:`oga_rs.contour_error` + :func:`oga_rs.contour_summary`. ``ValueError``
    when no λ of an axis is admissible or when the number of combinations
    exceeds ``max_evaluations``.

    Parameters
    ----------
    machine : Machine
        The machine.
    setpoints : polars.DataFrame
        Joint setpoints ``t`` (s), ``X, Y, Z`` (mm), ``A, C`` (deg).
    models : mapping of str to (array_like, array_like)
        Axis → (a, b) of its position open loop A y = B u(t−1) at the setpoints'
        period (e.g. (4.10) for Y at 1 ms, with an exact integrator).
    c : array_like
        C(q⁻¹) of Table 4.5.
    n1, n2, nu : int
        Horizons, samples.
    lams : array_like, optional
        The λ grid (default the thesis's 100 values).
    tool : Tool, optional
        The tool (default ball r = 5 mm).
    tilt_deg, yaw_deg : float
        Tool orientation, deg (tilt 0: the 3-axis part of Ch.4).
    %(margin_bounds)s
    friction : bool
        Friction in the drive model.
    max_evaluations : int
        Largest number of λ combinations evaluated.

    Returns
    -------
    BestLambda
        The best λ, its controllers and ε̄ (µm), and every candidate's checks.
    """
    if not isinstance(models, Mapping) or not models:
        raise ValueError("`models` must map at least one axis name to (a, b)")
    axes = list(models)
    lam_grid = THESIS_LAMBDA_GRID if lams is None else _arr(lams, "lams")
    n1, n2, nu = _int(n1, "n1", 1), _int(n2, "n2", 1), _int(nu, "nu", 1)
    gm_db, pm_deg = _float(gm_db, "gm_db"), _float(pm_deg, "pm_deg")
    if "t" not in setpoints.columns or setpoints.height < 2:
        raise ValueError("`setpoints` needs a column 't' and at least 2 samples")
    te = float(setpoints["t"][1] - setpoints["t"][0])
    c_ = _arr(c, "c")

    rows: list[dict] = []
    ok: dict[str, list[int]] = {}
    traj: dict[str, dict[int, np.ndarray]] = {}
    laws: dict[str, dict[int, RST]] = {}
    for axis in axes:
        a, b = (_arr(p, f"models[{axis!r}]") for p in models[axis])
        sweep = lambda_sweep(a, b, c_, n1, n2, nu, lam_grid, dt=te)
        ok[axis], traj[axis], laws[axis] = [], {}, {}
        for i, rec in enumerate(sweep.iter_rows(named=True)):
            stable_ok = bool(rec["stable"]) and rec["gm_db"] >= gm_db - 1e-9 and rec["pm_deg"] >= pm_deg - 1e-9
            row = {
                "axis": axis,
                "lam": float(rec["lam"]),
                "gm_db": rec["gm_db"],
                "pm_deg": rec["pm_deg"],
                "stable_ok": stable_ok,
                "limits_ok": None,
                "worst_util": None,
                "reversal_violations": None,
            }
            if stable_ok:
                rst = design(a, b, c_, n1, n2, nu, float(rec["lam"]))
                resp = simulate_nonlinear(machine, setpoints, rst, axes=(axis,), friction=friction)
                u = utilisation(machine, resp, axes=[axis])
                per = np.column_stack([u[f"{axis}_{k}_util"].to_numpy() for k in KINDS])
                rev = reversal_instants(resp[axis].to_numpy(), te)
                away = np.concatenate([per[~rev, :3].max(axis=0, initial=0.0), per[:, 3:].max(axis=0)])
                row.update(
                    limits_ok=bool(away.max() <= 1.0),
                    worst_util=float(away.max()),
                    reversal_violations=int((per[rev, :3] > 1.0).any(axis=1).sum()),
                )
                if row["limits_ok"]:
                    ok[axis].append(i)
                    traj[axis][i] = resp[axis].to_numpy()
                    laws[axis][i] = rst
            rows.append(row)
        if not ok[axis]:
            raise ValueError(
                f"axis {axis}: no λ of the grid meets (2.28) (GM >= {gm_db} dB, PM >= {pm_deg} deg) and the limits"
            )
    n_comb = int(np.prod([len(ok[a]) for a in axes]))
    if n_comb > max_evaluations:
        raise ValueError(f"{n_comb} λ combinations exceed max_evaluations = {max_evaluations}: pass a coarser `lams`")

    best, best_v = None, np.inf
    for combo in product(*(ok[a] for a in axes)):
        resp = setpoints.with_columns([pl.Series(a, traj[a][i]) for a, i in zip(axes, combo)])
        v = _mean_abs_um(machine, setpoints, resp, tool, tilt_deg, yaw_deg)
        # Strictly better beyond the tie tolerance: ties stay with the earlier (lower λ) pair.
        if best is None or v < best_v * (1 - TIE_RTOL) - TIE_ATOL * 1e3:
            best, best_v = combo, v
    lam = {a: float(lam_grid[i]) for a, i in zip(axes, best)}  # pyright: ignore[reportArgumentType]
    rst = {a: laws[a][i] for a, i in zip(axes, best)}  # pyright: ignore[reportArgumentType]
    response = simulate_nonlinear(machine, setpoints, rst, axes=tuple(axes), friction=friction)
    schema = {
        "axis": pl.Utf8,
        "lam": pl.Float64,
        "gm_db": pl.Float64,
        "pm_deg": pl.Float64,
        "stable_ok": pl.Boolean,
        "limits_ok": pl.Boolean,
        "worst_util": pl.Float64,
        "reversal_violations": pl.Int64,
    }
    return BestLambda(lam, rst, best_v, pl.DataFrame(rows, schema=schema), n_comb, response)
