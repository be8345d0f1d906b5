"""Gain-schedule searches (thesis Ch.2 §3.3-3.6, Ch.3, Ch.4 §1-2).

* :func:`best_fixed` - the reference case r0 (best fixed K^P, K^F, Table 3.2);
* :func:`oga_a` - OGA(a): geometric horizons of Algorithm 1, gain template
  (2.46)-(2.49), amplitude grid (2.51);
* :func:`oga_b` - OGA(b): fixed receding horizon N, first-step grid (2.60)-(2.61).

``gains`` selects the case: ``"kp"`` (a1/b1), ``"kf"`` (a2/b2), ``"both"``
(a3/b3) or ``"global"`` (a4/b4). Initial gains (2.45) default to the best
fixed gains of Table 3.2; axes listed in ``fixed_axes`` keep their initial
gains. Every search runs in the Rust core with the GIL released.

Position controller: P + velocity feed-forward (Ch.2–3) by default; with
``rst=`` (an :class:`oga_rs.gpc.RST` or a mapping axis → RST) the axes run the
GPC/RST controller of Ch.4 §3 with K^global after it (Fig 4.15) and only the
``"global"`` case exists (GPC + OGA(a4), Table 4.3 f2b). Its K^global range is
``config.kglobal_range`` or :func:`oga_rs.gpc.global_gain_range` (stability of
the RST loop and kinematic/current limits of the closed loop, lower bound
``config.kglobal_min``); the schedule's ``kp_*``/``kf_*`` columns are NaN.
Units: K^P in m/min/mm (rotary rad/min/mrad), K^F and K^global unitless,
contour errors in µm in the metrics.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from . import _core
from ._docstrings import Shared
from .contour import Tool, contour_error, contour_summary, default_window
from .geometry import polyline_curvature, portions
from .kinematics import fkt
from .machine import Machine, frame_axes
from .setpoints import MOVING_TOL, Setpoints
from .simulation import simulate, tracking_summary

__all__ = [
    "BEST_T0_A",
    "BEST_T0_B",
    "COMBINATIONS",
    "EXHAUSTIVE_LIMIT",
    "GAIN_CASES",
    "MOVING_TOL",
    "SWEEP_T0",
    "TABLE_3_2_KF",
    "TABLE_3_2_KP",
    "WORSE_RTOL",
    "OgaConfig",
    "SearchResult",
    "WorseThanInitialWarning",
    "best_fixed",
    "fixed",
    "horizon_starts",
    "moving_axes",
    "oga_a",
    "oga_b",
    "optimise",
]

#: Best fixed gains of Table 3.2 (thesis part): the default initial gains (2.45).
TABLE_3_2_KP = {"Y": 1.2, "Z": 1.8, "A": 1.0}
TABLE_3_2_KF = {"Y": 0.9, "Z": 0.8, "A": 0.9}

#: The T0 values of the thesis's sweeps, Table 3.8: Ra1-Ra5 for OGA(a), Rb1-Rb5 for OGA(b).
SWEEP_T0 = {"a": (1.0, 0.2, 0.1, 0.05, 0.01), "b": (0.1, 0.05, 0.01, 0.001, 0.0001)}

#: How a decision combines the axes' candidates (``OgaConfig.combination``).
COMBINATIONS: tuple[str, ...] = tuple(_core.COMBINATIONS)

#: Combinations per decision up to which ``combination="auto"`` enumerates them all.
EXHAUSTIVE_LIMIT: int = _core.EXHAUSTIVE_LIMIT

#: T0 of the best cases of Table 3.8/3.9 (Ra1 = 1, Ra3 = 0.1; Rb2 = 0.05, Rb3 = 0.01, Rb4 = 0.001).
BEST_T0_A = {"kp": 1.0, "kf": 0.1, "both": 0.1, "global": 1.0}
BEST_T0_B = {"kp": 0.05, "kf": 0.001, "both": 0.01, "global": 0.05}

GAIN_CASES = ("kp", "kf", "both", "global")


#: Parameter and result descriptions shared by the searches (``%(inputs)s``, ``%(returns)s``, … in their docstrings).
_DOCS = Shared(
    target="""
        machine : Machine
            The machine (drives, limits, K^P/K^F ranges of Table 3.1).
        setpoints : polars.DataFrame
            Planned joint setpoints: ``t`` (s, uniform) and ``X, Y, Z`` (mm), ``A, C`` (deg).
    """,
    gains="""
        gains : {"kp", "kf", "both", "global"}
            The tuned gains: case 1, 2, 3 or 4 (a1..a4 / b1..b4).
    """,
    pose="""
        tool : Tool, optional
            The tool (default ``Tool.ball(5)``, mm).
        tilt_deg, yaw_deg : float
            Tool orientation θt, θn of Fig 1.3, deg.
    """,
    axes="""
        axes : sequence of str, optional
            Simulated axes (default: the moving ones).
    """,
    inputs="""
        %(target)s
        %(gains)s
        %(pose)s
        %(axes)s
    """,
    config="""
        config : OgaConfig
            Search settings (Table 3.4).
    """,
    rst="""
        rst : RST or mapping, optional
            Run the GPC/RST position controller of Ch.4 §3 instead of P + FFW
            (``gains="global"`` only).
    """,
    returns="""
        Returns
        -------
        SearchResult
            The schedule (K^P m/min/mm, K^F and K^global unitless per sample), the
            response, contour errors (mm; metrics in µm) and bookkeeping.
    """,
)


@dataclass(frozen=True)
class OgaConfig:
    """Search settings; defaults are Table 3.4 (and the best T0 of Table 3.9).

    Attributes
    ----------
    p0 : int or None
        Number of potential values per gain (2.53); ``None``: OGA(a) 10, OGA(b) 5.
    t0 : float, "sweep" or None
        Variation factor T0 (2.55), unitless; ``None`` takes the best case of Table 3.9;
        ``"sweep"`` runs the five T0 of Table 3.8 for the method (Ra1-Ra5 = 1, 0.2, 0.1,
        0.05, 0.01; Rb1-Rb5 = 0.1, 0.05, 0.01, 0.001, 0.0001) and returns the best, the
        sweep in ``counts["t0_sweep"]``.
    k_l : float
        Length of the sinusoidal part of OGA(a)'s template (2.48), fraction of the horizon (0.3).
    horizon : int
        OGA(b)'s fixed horizon N (2.6), samples (25: 0.144 s at 6 ms).
    c0 : float
        Algorithm 1's linear-portion curvature bound, mm⁻¹ (0.02).
    lambda_p, lambda_f : float
        Weights of (2.24) (0).
    fallback : bool
        When a search ends with a larger mean |ε_C| (µm) than its initial gains (it always
        warns then, :class:`WorseThanInitialWarning`), return the initial schedule instead,
        with ``counts["fallback"] = True``.
    combination : {"auto", "exhaustive", "descent"}
        How a decision searches the product of the axes' candidate sets: ``"exhaustive"``
        (every combination, exact; refused above 2e7), ``"descent"`` (block-coordinate
        descent over the axes from the best of the hold candidate and the seeds where every
        axis takes the same grid steps: each axis's candidates with the others fixed, then,
        with ``descent_pairs``, each pair of axes' product, repeated to a fixed point; never
        worse than holding), ``"auto"`` (exhaustive up to ``exhaustive_limit`` combinations
        per decision, descent above). ``counts`` says how many decisions each took.
    exhaustive_limit : int
        Combinations per decision up to which ``"auto"`` enumerates them all (2e4).
    descent_pairs : bool
        The descent also searches each pair of axes' product (not only single axes).
    pair_screen : int
        With ``descent_pairs``: 0 evaluates every pair of axes' product exactly; n > 0 (32)
        rates every two-axis move by a linearised estimate of the horizon cost (the
        per-sample contour errors of the single-axis moves added up, module
        ``linear_screen``) and evaluates only the n best-rated moves exactly.
    gap_check : bool
        At every descent decision also enumerate the product (when it is at most 2e7) and
        report the gap to the exhaustive optimum, % of cost (2.23), in ``counts["gap"]``
        (slow: for checks on reduced problems).
    kglobal_range : (float, float) or None
        Admissible K^global (unitless); ``None`` gives (4.4)-(4.5) per axis:
        [kglobal_min, min(K^P,max / K^P_0, K^F,max / K^F_0)] with the initial gains.
    kglobal_min : float
        Lower bound of K^global when ``kglobal_range`` is ``None``.
    friction : bool
        Coulomb + viscous friction in the drive model.
    estimator : str
        Feed-vector estimator of the contour error (``"exact"`` or ``"thesis"``).
    brute_force : bool
        Evaluate every candidate by a full simulation (reference for the fast path).
    """

    p0: int | None = None
    t0: float | str | None = None
    k_l: float = 0.3
    horizon: int = 25
    c0: float = 0.02
    lambda_p: float = 0.0
    lambda_f: float = 0.0
    kglobal_range: tuple[float, float] | None = None
    kglobal_min: float = 0.5
    friction: bool = True
    estimator: str = "exact"
    brute_force: bool = False
    fallback: bool = False
    combination: str = "auto"
    exhaustive_limit: int = EXHAUSTIVE_LIMIT
    descent_pairs: bool = True
    pair_screen: int = _core.PAIR_SCREEN_TOP
    gap_check: bool = False


@dataclass
class SearchResult:
    """Outcome of a search: the per-sample gain schedule, the simulated
    response with it, contour errors, metrics and bookkeeping.

    Attributes
    ----------
    method : str
        ``"fixed"`` (given gains), ``"r0"`` (best fixed gains), ``"OGA(a)"``,
        ``"OGA(b)"`` or ``"optimise"``.
    gains : str
        The tuned gains (``"fixed"``, ``"kp"``, ``"kf"``, ``"both"``, ``"global"``).
    schedule : polars.DataFrame
        ``t`` (s) and ``kp_<axis>`` (m/min/mm; rotary rad/min/mrad),
        ``kf_<axis>``, ``kg_<axis>`` (unitless) per sample.
    response : polars.DataFrame
        The simulated response (:func:`oga_rs.simulate`'s columns).
    contour : polars.DataFrame
        Per-sample contour errors (:func:`oga_rs.contour_error`, mm).
    metrics : dict
        :func:`oga_rs.contour_summary` of ε_C (µm).
    utilisation : polars.DataFrame
        Per-axis tracking errors and utilisations (:func:`oga_rs.simulation.tracking_summary`).
    counts : dict
        Search statistics (candidates, infeasible instants, ...).
    wall_time_s : float
        Wall time of the search, s.
    config : dict
        The settings, gains, tool, machine and controller the result was made with.
    """

    method: str
    gains: str
    schedule: pl.DataFrame
    response: pl.DataFrame
    contour: pl.DataFrame
    metrics: dict[str, Any]
    utilisation: pl.DataFrame
    counts: dict[str, Any]
    wall_time_s: float
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def mean_abs_um(self) -> float:
        """ε̄ of (3.4), µm."""
        return float(self.metrics["mean_abs_um"])

    @property
    def vs_initial(self) -> float | None:
        """Mean |ε_C| (3.4) relative to the simulated initial gains: -0.2 is 20 %
        lower, +0.1 is 10 % worse (``None`` for results saved before it existed)."""
        v = self.counts.get("vs_initial")
        return None if v is None else float(v)

    def save(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write ``path/`` with schedule/response/contour Parquet files and
        ``result.json`` (metrics, counts, config). Refuses to replace an
        existing folder unless ``overwrite=True``."""
        p = Path(path)
        if p.exists() and any(p.iterdir()) and not overwrite:
            raise FileExistsError(f"{p} exists and is not empty; pass overwrite=True")
        p.mkdir(parents=True, exist_ok=True)
        self.schedule.write_parquet(p / "schedule.parquet")
        self.response.write_parquet(p / "response.parquet")
        self.contour.write_parquet(p / "contour.parquet")
        self.utilisation.write_parquet(p / "utilisation.parquet")
        meta = {
            "format": "oga-rs search result 1",
            "method": self.method,
            "gains": self.gains,
            "metrics": {k: v for k, v in self.metrics.items() if not isinstance(v, (list, np.ndarray))},
            "counts": self.counts,
            "wall_time_s": self.wall_time_s,
            "config": self.config,
        }
        tmp = p / "result.json.tmp"
        tmp.write_text(json.dumps(meta, indent=2, default=float))
        tmp.replace(p / "result.json")
        return p

    @classmethod
    def load(cls, path: str | Path) -> SearchResult:
        p = Path(path)
        meta_path = p / "result.json"
        if not meta_path.exists():
            raise FileNotFoundError(f"{p} is not a saved search result (no result.json)")
        meta = json.loads(meta_path.read_text())
        return cls(
            method=meta["method"],
            gains=meta["gains"],
            schedule=pl.read_parquet(p / "schedule.parquet"),
            response=pl.read_parquet(p / "response.parquet"),
            contour=pl.read_parquet(p / "contour.parquet"),
            metrics=meta["metrics"],
            utilisation=pl.read_parquet(p / "utilisation.parquet"),
            counts=meta["counts"],
            wall_time_s=meta["wall_time_s"],
            config=meta["config"],
        )


#: Show a progress bar (fed by the Rust core's counter) during searches.
SHOW_PROGRESS = False


def _run_core(label: str, fn, *args, **kwargs):
    """Run a core search in a worker thread (the core releases the GIL) while
    this thread polls the core's progress counter; Ctrl-C asks the core to
    stop at its next decision and re-raises KeyboardInterrupt."""
    import threading

    box: dict[str, Any] = {}
    # The end of the core call, set by the worker. Not `Thread.join`: on
    # CPython 3.11 a join interrupted by Ctrl-C marks a live thread as stopped
    # (bpo-45274's fix), so a later join returned at once and the interpreter
    # shut down under the running core: "FATAL: exception not rethrown", abort.
    finished = threading.Event()

    def target() -> None:
        try:
            box["out"] = fn(*args, **kwargs)
        except BaseException as e:  # re-raised in the calling thread
            box["err"] = e
        finally:
            finished.set()

    worker = threading.Thread(target=target, name=f"oga-{label}", daemon=True)
    worker.start()
    progress_bar = None
    task = None
    try:
        if SHOW_PROGRESS:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            progress_bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total}"),
                TimeElapsedColumn(),
                transient=True,
            )
            progress_bar.start()
            task = progress_bar.add_task(label, total=None)
        while not finished.wait(0.1):
            if progress_bar is not None:
                done, total = _core.progress()
                progress_bar.update(task, completed=done, total=total or None)  # pyright: ignore[reportArgumentType]
    except KeyboardInterrupt:
        _wait_cancelled(finished)
        raise
    finally:
        if progress_bar is not None:
            progress_bar.stop()
    if "err" in box:
        raise box["err"]
    return box["out"]


def _wait_cancelled(finished: Any) -> None:
    """Ask the core to stop and wait until its call has returned. The request
    is repeated: a search clears the flag when it starts, so one sent before
    that would be lost; a second Ctrl-C keeps waiting (the core stops at its
    next decision; leaving before would shut the interpreter down under it)."""
    while True:
        try:
            _core.cancel()
            if finished.wait(0.05):
                return
        except KeyboardInterrupt:
            continue


# ------------------------------------------------------------------ helpers
def moving_axes(
    setpoints: pl.DataFrame, tol: float = MOVING_TOL, joints: Sequence[str] | None = None
) -> tuple[str, ...]:
    """The axes whose setpoints span more than ``tol``; the default axis set of every search.

    Parameters
    ----------
    setpoints : polars.DataFrame
        Joint setpoints ``X, Y, Z`` (mm), ``A, C`` or ``B, C`` (deg).
    tol : float
        Largest span (max - min) that still counts as not moving, mm or deg (``MOVING_TOL``, 1e-6).
    joints : sequence of str, optional
        The machine's joints (:attr:`Machine.axes`); default: from the columns
        (:func:`oga_rs.machine.frame_axes`).

    Returns
    -------
    tuple of str
        The moving axes, in the order X, Y, Z, A (or B), C.
    """
    if isinstance(setpoints, Setpoints):
        return Setpoints.of(setpoints, joints).moving(tol)
    joints = frame_axes(setpoints.columns) if joints is None else tuple(joints)
    return tuple(a for a in joints if float(setpoints[a].max() - setpoints[a].min()) > tol)  # pyright: ignore[reportOperatorIssue, reportArgumentType]


class WorseThanInitialWarning(UserWarning):
    """A search ended with a larger mean |ε_C| (3.4) than its initial gains."""


#: Relative slack before a result counts as worse than its initial gains (rounding).
WORSE_RTOL = 1e-9


def _against_initial(result: SearchResult, initial: tuple, fallback: bool, stacklevel: int = 3) -> SearchResult:
    """Attach ``counts["vs_initial"]`` (mean |ε_C| relative to the simulated
    initial schedule, -0.2 = 20 % lower); warn when the search ended worse; with
    ``fallback`` return the initial schedule instead, flagged in ``counts``.

    ``initial`` is the `_finish` tuple of the initial schedule; ``stacklevel``
    makes the warning point at the caller of the public search function."""
    schedule, response, ce, summary, util = initial
    start = float(summary["mean_abs_um"])
    end = result.mean_abs_um
    vs = end / start - 1.0 if start > 0 else 0.0
    result.counts["initial_mean_abs_um"] = start
    result.counts["vs_initial"] = vs
    result.counts["fallback"] = False
    worse = end > start * (1.0 + WORSE_RTOL)
    if worse:
        what = (
            "returning the initial schedule (fallback=True)"
            if fallback
            else "pass fallback=True to get the initial schedule back"
            + (
                " (this is the best of the T0 sweep)"
                if result.config.get("t0_mode") == "sweep"
                else ', or try another T0 (t0="sweep")'
            )
        )
        warnings.warn(
            f"{result.method} {result.gains} ended at mean |eps_C| {end:.4f} µm, worse than its initial gains' {start:.4f} µm "
            f"({vs * 100:+.1f} %); {what}",
            WorseThanInitialWarning,
            stacklevel=stacklevel,
        )
    if worse and fallback:
        counts = {**result.counts, "fallback": True, "searched_mean_abs_um": end, "vs_initial": 0.0}
        return SearchResult(
            result.method,
            result.gains,
            schedule,
            response,
            ce,
            summary,
            util,
            counts,
            result.wall_time_s,
            {**result.config, "fallback": True},
        )
    return result


def _reference(machine: Machine, sp: Setpoints, tool: Tool, tilt_deg: float, yaw_deg: float, estimator: str):
    """The contour reference with exactly the options `contour_error` uses;
    samples that do not cut (:meth:`Setpoints.cutting`) count 0 in the
    objective, as they are left out of the summary."""
    clu = fkt(machine, sp.q)
    w = default_window(sp.te)
    return _core.ContourReference(
        clu,
        tool.kind,
        tool.R,
        tool.r,
        float(tilt_deg),
        float(yaw_deg),
        estimator=estimator,
        drop_standstill=True,
        window_back=w,
        window_ahead=w,
        cutting=sp.cutting(),
    )


def _gain_maps(machine: Machine, axes: Sequence[str], kp: Mapping[str, float] | None, kf: Mapping[str, float] | None):
    kp = dict(kp or {})
    kf = dict(kf or {})
    for name, m in (("initial_kp", kp), ("initial_kf", kf)):
        unknown = set(m) - set(machine.axes)
        if unknown:
            raise ValueError(f"`{name}`: unknown axis name(s) {sorted(unknown)}")
    out_p, out_f = {}, {}
    for a in axes:
        out_p[a] = float(kp.get(a, TABLE_3_2_KP.get(a, machine.axis(a)["gains"]["kp_nominal"])))  # pyright: ignore[reportArgumentType]
        out_f[a] = float(kf.get(a, TABLE_3_2_KF.get(a, machine.axis(a)["gains"]["kf_nominal"])))  # pyright: ignore[reportArgumentType]
    return out_p, out_f


def _kglobal_range(machine: Machine, axis: str, kp0: float, kf0: float, config: OgaConfig) -> tuple[float, float]:
    """(4.3)-(4.5): K^global,max = min(K^P,max/K^P*, K^F,max/K^F*)."""
    if config.kglobal_range is not None:
        return tuple(map(float, config.kglobal_range))  # pyright: ignore[reportReturnType]
    hi_p = machine.kp_range(axis)[1] / kp0 if kp0 > 0 else np.inf
    hi_f = machine.kf_range(axis)[1] / kf0 if kf0 > 0 else np.inf
    hi = float(min(hi_p, hi_f))
    lo = min(config.kglobal_min, hi)
    return lo, hi


def horizon_starts(reference_cc: np.ndarray, c0: float = 0.02, min_length: float = 0.5) -> list[int]:
    """Algorithm 1 (Fig 3.10): horizon starts (sample indices) at the
    boundaries of the linear portions (|κ| ≤ C0) and at the curvature peaks of
    the reference C_C path, one C_C point per setpoint sample. Standstill
    samples (repeated points) take the curvature of the last moving sample.
    Portions shorter than ``min_length`` mm (the curvature of the few µm-long
    steps of a final deceleration is noise) are merged into the previous one.

    Parameters
    ----------
    reference_cc : numpy.ndarray (N, 3)
        Reference contact points C_C, one per setpoint sample, mm.
    c0 : float
        Curvature bound of the linear portions, mm⁻¹.
    min_length : float
        Shortest portion kept on its own, mm.

    Returns
    -------
    list of int
        Sample indices where the horizons start (the first is 0).
    """
    cc = np.asarray(reference_cc, dtype=np.float64)
    moved = np.concatenate([[True], np.linalg.norm(np.diff(cc, axis=0), axis=1) > 1e-9])
    idx = np.flatnonzero(moved)
    kappa_v = polyline_curvature(cc[idx])
    s_v = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cc[idx], axis=0), axis=1))])
    table = portions(kappa_v, s_v, c0=c0)
    starts = [
        int(idx[i]) for i, length in zip(table["i_start"].to_list(), table["length"].to_list()) if length >= min_length
    ]
    starts = sorted(set(starts))
    if not starts or starts[0] != 0:
        starts = [0] + starts
    return starts


def _finish(
    machine,
    sp: Setpoints,
    axes,
    kp_sched,
    kf_sched,
    kg_sched,
    tool,
    tilt_deg,
    yaw_deg,
    estimator,
    friction,
    rst=None,
):
    n = len(sp)
    if rst is None:
        response = simulate(machine, sp, kp=kp_sched, kf=kf_sched, kglobal=kg_sched, axes=axes, friction=friction)
    else:
        from .gpc import simulate_nonlinear

        response = simulate_nonlinear(machine, sp, rst, axes=axes, kglobal=kg_sched, friction=friction)
        nan = np.full(n, np.nan)  # an RST loop has no K^P, K^F
        kp_sched = {a: nan for a in axes}
        kf_sched = {a: nan for a in axes}
    ce = contour_error(machine, sp, response, tool=tool, tilt_deg=tilt_deg, yaw_deg=yaw_deg, estimator=estimator)
    summary = contour_summary(ce)
    cols: dict[str, Any] = {"t": sp.frame["t"].to_numpy()}
    if "s" in sp.frame.columns:
        cols["s"] = sp.frame["s"].to_numpy()
    for a in axes:
        cols[f"kp_{a}"] = np.asarray(kp_sched[a], dtype=np.float64) * np.ones(n)
        cols[f"kf_{a}"] = np.asarray(kf_sched[a], dtype=np.float64) * np.ones(n)
        cols[f"kg_{a}"] = np.asarray(kg_sched[a], dtype=np.float64) * np.ones(n)
    return pl.DataFrame(cols), response, ce, summary, tracking_summary(machine, response, axes)


# ----------------------------------------------------------------- searches
def _pair_text(config: OgaConfig) -> str:
    """The descent's blocks as ``counts["combination_method"]`` names them."""
    if config.pair_screen:
        return f"axes and pairs of axes (the {config.pair_screen} best of a linearised screen of every pair move)"
    return "axes and pairs of axes"


def _count(name: str, value: int) -> int:
    """A count setting (an int >= 0), checked; the error names the setting."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)


@_DOCS
def best_fixed(
    machine: Machine,
    setpoints: pl.DataFrame | Setpoints,
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    axes: Sequence[str] | None = None,
    *,
    dkp: float = 0.1,
    dkf: float = 0.01,
    coarse: tuple[int, int] = (5, 10),
    exhaustive_limit: int = _core.FIXED_EXHAUSTIVE_LIMIT,
    coarse_limit: int = _core.FIXED_COARSE_LIMIT,
    starts: int = _core.FIXED_STARTS,
    config: OgaConfig = OgaConfig(),
) -> SearchResult:
    """Best fixed gains r0 (Ch.3 §1.3): grid ΔK^P = 0.1, ΔK^F = 0.01 over the
    admissible ranges of Table 3.1, minimum mean |ε_C| (3.4), constraints
    (2.29)-(2.38) with the relative rule against the nominal gains (Table 3.3).
    Each axis's grid is simulated once; the combinations are enumerated when
    their product is at most ``exhaustive_limit``, otherwise searched on the
    coarse sub-grid (every ``coarse`` = (K^P, K^F)-th point; enumerated when
    that product is at most ``coarse_limit``, else a coordinate descent over
    the axes from seeds and ``starts`` spread starts) and refined by an exact
    coordinate descent over the axes on the full grid (after a coarse descent,
    also from the best point where every axis takes the same gains, the better
    end kept; on a large grid within a window of one coarse stride that moves
    with the descent, only the points it needs simulated, and
    ``counts["admissible_sizes"]`` then counts the simulated points). ``result.counts["method"]`` names the path;
    ``result.vs_initial`` compares with Table 3.2's gains (the other searches'
    default start).

    Parameters
    ----------
    %(target)s
    %(pose)s
    axes : sequence of str, optional
        Simulated axes (default: the moving ones, span > ``MOVING_TOL``).
    dkp : float
        Grid step of K^P, m/min/mm (0.1).
    dkf : float
        Grid step of K^F (0.01).
    coarse : (int, int)
        Coarse-grid strides (K^P, K^F steps) when the grid is too large to be exhaustive.
    exhaustive_limit : int
        Largest number of full-grid combinations searched exhaustively.
    coarse_limit : int
        Largest number of coarse-grid combinations enumerated; above it the coarse
        stage is a coordinate descent over the axes (default 20 000: three axes
        and more at the default grid steps).
    starts : int
        Extra starts of that descent, spread over the grid by a fixed
        pseudo-random sequence (same result on every run), on each level whose
        lists hold at most 2000 admissible points in all (the coarse grid; the
        full grid when small). The descent moves one or two axes at a time, and
        ε_C can need several axes to change together; more starts reach more
        of its basins. 0 keeps only the seeds.
    config : OgaConfig
        Search settings (Table 3.4; ``fallback`` applies).

    %(returns)s

    Warns
    -----
    WorseThanInitialWarning
        When the result's mean |ε_C| is above that of Table 3.2's gains.
    """
    tool = tool or Tool.ball(5.0)
    sp = Setpoints.of(setpoints, machine.axes)
    q, te = sp.q, sp.te
    axes = sp.search_axes(axes)
    sp.check_limits(machine.limits_internal, axes)
    ref = _reference(machine, sp, tool, tilt_deg, yaw_deg, config.estimator)
    t0 = time.perf_counter()
    out = _run_core(
        "best fixed gains (r0)",
        _core.search_best_fixed,
        machine._core,
        ref,
        te,
        q,
        list(axes),
        np.array([machine.kp_range(a) for a in axes]),
        np.array([machine.kf_range(a) for a in axes]),
        np.array([[machine.axis(a)["gains"]["kp_nominal"], machine.axis(a)["gains"]["kf_nominal"]] for a in axes]),
        dkp=dkp,
        dkf=dkf,
        coarse_kp=coarse[0],
        coarse_kf=coarse[1],
        exhaustive_limit=exhaustive_limit,
        coarse_limit=coarse_limit,
        starts=_count("starts", starts),
        friction=config.friction,
    )
    wall = time.perf_counter() - t0
    kp = dict(zip(axes, out["kp"]))
    kf = dict(zip(axes, out["kf"]))
    kg = {a: 1.0 for a in axes}
    schedule, response, ce, summary, util = _finish(
        machine, sp, axes, kp, kf, kg, tool, tilt_deg, yaw_deg, config.estimator, config.friction
    )
    counts = {k: out[k] for k in ("method", "grid_sizes", "admissible_sizes", "simulations", "evaluations", "sweeps")}
    counts["core_metric_um"] = out["metric"] * 1000.0
    res = SearchResult(
        "r0",
        "fixed",
        schedule,
        response,
        ce,
        summary,
        util,
        counts,
        wall,
        {
            "dkp": dkp,
            "dkf": dkf,
            "coarse": list(coarse),
            "tool": asdict(tool),
            "tilt_deg": tilt_deg,
            "yaw_deg": yaw_deg,
            **_cfg(config),
            **_machine_record(machine),
        },
    )
    # The initial gains of r0 are Table 3.2's (the other searches' default start).
    kp_i, kf_i = _gain_maps(machine, axes, None, None)
    initial = _finish(machine, sp, axes, kp_i, kf_i, kg, tool, tilt_deg, yaw_deg, config.estimator, config.friction)
    return _against_initial(res, initial, config.fallback)


def _machine_record(machine: Machine) -> dict[str, Any]:
    """The machine a result was computed with (reports and re-runs reuse it)."""
    return {"machine": machine.name, "machine_source": machine.source, "machine_toml": machine._core.to_toml_str()}


def _cfg(config: OgaConfig) -> dict[str, Any]:
    d = asdict(config)
    d["kglobal_range"] = None if config.kglobal_range is None else list(config.kglobal_range)
    return d


def _rst_setup(machine, setpoints, rst, axes, config: OgaConfig):
    """Validated RST laws (core argument order) and the K^global ranges for the RST loop."""
    from .gpc import global_gain_range, rst_laws

    laws = rst_laws(rst, axes)
    if config.kglobal_range is not None:
        ranges = {a: tuple(map(float, config.kglobal_range)) for a in axes}
    else:
        ranges, _ = global_gain_range(
            machine, setpoints, rst, axes, kglobal_min=config.kglobal_min, friction=config.friction
        )
    return [laws[a] for a in axes], ranges


#: Absolute tie tolerance of a horizon cost per evaluated point, mm² (the core's
#: TIE_ATOL_PER_POINT: contour errors 1 nm RMS apart are the same choice).
TIE_ATOL_PER_POINT = 1e-12


def _gap_summary(rows: Sequence[tuple[int, float, float, float]], lengths: Mapping[int, int]) -> dict[str, Any]:
    """The descent's decisions against the exhaustive optimum: gap in % of the
    exhaustive cost (2.23), its median, maximum and how often it is not zero.
    Differences within the searches' tie tolerance (relative 1e-9, absolute
    TIE_ATOL_PER_POINT per point of the horizon, ``lengths[k]`` points) count as 0."""
    gaps = []
    for k, _hold, chosen, best in rows:
        diff = chosen - best
        tol = 1e-9 * abs(best) + 2.0 * TIE_ATOL_PER_POINT * lengths[k]
        gaps.append(0.0 if diff <= tol else (100.0 * diff / best if best > 0 else float("inf")))
    g = np.asarray(gaps, dtype=np.float64)
    return {
        "decisions": len(rows),
        "median_pct": float(np.median(g)) if g.size else 0.0,
        "mean_pct": float(g.mean()) if g.size else 0.0,
        "max_pct": float(g.max()) if g.size else 0.0,
        "differ_fraction": float((g > 0).mean()) if g.size else 0.0,
        "worse_than_hold": int(sum(1 for _, hold, chosen, _ in rows if chosen > hold * (1 + 1e-9))),
        "table": [{"sample": int(k), "hold": h, "chosen": c, "exhaustive": b} for k, h, c, b in rows],
    }


def _run_oga(method: str, config: OgaConfig, search_with: Callable[[OgaConfig], tuple[SearchResult, tuple]]):
    """One OGA search (``search_with(config)``), or the T0 sweep of Table 3.8 with
    ``config.t0 == "sweep"`` (one search per T0); then ``vs_initial``, the
    warning and the fallback (on the sweep's best)."""
    t0 = config.t0
    if isinstance(t0, str):
        if t0 != "sweep":
            raise ValueError(f'`t0` must be a number in (0, 1] or "sweep" (Table 3.8), got {t0!r}')
        t_start = time.perf_counter()
        runs = []
        for i, value in enumerate(SWEEP_T0[method], start=1):
            res, initial = search_with(replace(config, t0=value))
            runs.append((f"R{method}{i}", value, res))
        # Best mean |ε_C|; ties to the earlier T0 of Table 3.8.
        best = min(range(len(runs)), key=lambda i: (runs[i][2].mean_abs_um, i))
        res = runs[best][2]
        start = float(initial[3]["mean_abs_um"])
        res.counts["t0_sweep"] = [
            {
                "case": name,
                "t0": value,
                "mean_abs_um": r.mean_abs_um,
                "vs_initial": r.mean_abs_um / start - 1.0 if start > 0 else 0.0,
                "time_s": r.wall_time_s,
                "chosen": i == best,
            }
            for i, (name, value, r) in enumerate(runs)
        ]
        res.counts["t0"] = runs[best][1]
        res.config["t0_mode"] = "sweep"
        res.wall_time_s = time.perf_counter() - t_start
        return _against_initial(res, initial, config.fallback, stacklevel=4)
    if t0 is not None and not isinstance(t0, (int, float)):
        raise ValueError(f'`t0` must be a number in (0, 1] or "sweep" (Table 3.8), got {t0!r}')
    res, initial = search_with(config)
    return _against_initial(res, initial, config.fallback, stacklevel=4)


def _search_oga(
    method,
    machine,
    setpoints,
    gains,
    tool,
    tilt_deg,
    yaw_deg,
    axes,
    fixed_axes,
    initial_kp,
    initial_kf,
    config,
    rst=None,
):
    if gains not in GAIN_CASES:
        raise ValueError(f"`gains` must be one of {GAIN_CASES}, got {gains!r}")
    if rst is not None and gains != "global":
        raise ValueError(
            f'the RST (GPC) position controller has no K^P or K^F: only gains="global" can be tuned (Ch.4 §3.2), got {gains!r}'
        )
    tool = tool or Tool.ball(5.0)
    sp = Setpoints.of(setpoints, machine.axes)
    q, te = sp.q, sp.te
    axes = sp.search_axes(axes)
    if not axes:
        raise ValueError("no axis moves in these setpoints")
    for a in (*axes, *fixed_axes):
        if a not in machine.axes:
            raise ValueError(f"unknown axis name {a!r} (expected one of {', '.join(machine.axes)})")
    sp.check_limits(machine.limits_internal, axes)
    p0 = config.p0 if config.p0 is not None else (10 if method == "a" else 5)
    t0 = config.t0 if config.t0 is not None else (BEST_T0_A if method == "a" else BEST_T0_B)[gains]
    if p0 < 2:
        raise ValueError(f"p0 must be >= 2 (2.53), got {p0}")
    if not (0.0 < t0 <= 1.0):
        raise ValueError(f"T0 must lie in (0, 1] (2.55), got {t0}")
    kp0, kf0 = _gain_maps(machine, axes, initial_kp, initial_kf)
    for a in axes:
        for name, v, (lo, hi) in (
            ("initial_kp", kp0[a], machine.kp_range(a)),
            ("initial_kf", kf0[a], machine.kf_range(a)),
        ):
            if rst is None and not (lo - 1e-12 <= v <= hi + 1e-12):
                raise ValueError(
                    f"`{name}` for axis {a} = {v} is outside the admissible range [{lo}, {hi}] (Table 3.1)"
                )
    laws, kg_ranges = None, {}
    if rst is not None:
        laws, kg_ranges = _rst_setup(machine, sp, rst, axes, config)
    else:
        kg_ranges = {a: _kglobal_range(machine, a, kp0[a], kf0[a], config) for a in axes}
    ref = _reference(machine, sp, tool, tilt_deg, yaw_deg, config.estimator)
    starts: list[int] = []
    if method == "a":
        starts = horizon_starts(np.asarray(ref.contacts()["cc"]), config.c0)
    elif not (1 <= config.horizon < len(q)):
        raise ValueError(f"horizon N = {config.horizon} must lie in [1, {len(q)}) samples")
    tuned = ["none" if a in fixed_axes else gains for a in axes]
    t_start = time.perf_counter()
    out = _run_core(
        f"OGA({method}{'1234'[GAIN_CASES.index(gains)]})",
        _core.search_oga,
        machine._core,
        ref,
        te,
        q,
        list(axes),
        tuned,
        np.array([[kp0[a], kf0[a], 1.0] for a in axes]),
        np.array([machine.kp_range(a) for a in axes]),
        np.array([machine.kf_range(a) for a in axes]),
        np.array([kg_ranges[a] for a in axes], dtype=np.float64),
        np.array([[config.lambda_p, config.lambda_f] for _ in axes], dtype=np.float64),
        p0,
        t0,
        method,
        horizon=config.horizon,
        starts=starts,
        k_l=config.k_l,
        brute_force=config.brute_force,
        friction=config.friction,
        rst=laws,
        combination=config.combination,
        exhaustive_limit=int(config.exhaustive_limit),
        pairs=config.descent_pairs,
        pair_screen=_count("pair_screen", config.pair_screen),
        gap_check=config.gap_check,
    )
    wall = time.perf_counter() - t_start
    kp = dict(zip(axes, out["kp"]))
    kf = dict(zip(axes, out["kf"]))
    kg = dict(zip(axes, out["kg"]))
    schedule, response, ce, summary, util = _finish(
        machine, sp, axes, kp, kf, kg, tool, tilt_deg, yaw_deg, config.estimator, config.friction, rst
    )
    for a, x in zip(axes, out["x"]):
        # The search's own trajectory and the straight re-simulation must agree exactly.
        if not np.array_equal(np.asarray(x), response[a].to_numpy()):
            raise RuntimeError(f"internal error: search trajectory of axis {a} differs from its re-simulation")
    counts = {
        k: out[k]
        for k in (
            "simulated_candidates",
            "evaluated_combinations",
            "infeasible_hold_instants",
            "decisions",
            "total_cost",
            "exhaustive_decisions",
            "descent_decisions",
            "descent_sweeps",
        )
    }
    counts["combination"] = config.combination
    counts["combination_method"] = (
        "exhaustive product"
        if out["descent_decisions"] == 0
        else f"block-coordinate descent over {_pair_text(config) if config.descent_pairs else 'axes'} from the hold candidate and uniform-step seeds"
        if out["exhaustive_decisions"] == 0
        else f"exhaustive product up to {config.exhaustive_limit} combinations, block-coordinate descent over axes above"
    )
    if config.gap_check:
        last = len(q) - 1
        if method == "b":
            lengths = {k: min(config.horizon, last - k) for k, *_ in out["gap"]}
        else:
            ends = {s_: e for s_, e in zip(starts, [*starts[1:], last])}
            lengths = {k: max(ends[k] - k, 1) for k, *_ in out["gap"]}
        counts["gap"] = _gap_summary(out["gap"], lengths)
    counts["t0"] = t0
    counts["horizon_starts"] = starts
    cfg = {
        **_cfg(config),
        **_machine_record(machine),
        "p0": p0,
        "t0": t0,
        "tool": asdict(tool),
        "tilt_deg": tilt_deg,
        "yaw_deg": yaw_deg,
        "axes": list(axes),
        "fixed_axes": list(fixed_axes),
        "initial_kp": kp0,
        "initial_kf": kf0,
        "kglobal_ranges": {a: list(kg_ranges[a]) for a in axes},
        **_controller_record(rst, axes),
    }
    if rst is not None:
        cfg["initial_kp"] = cfg["initial_kf"] = {}
    res = SearchResult(f"OGA({method})", gains, schedule, response, ce, summary, util, counts, wall, cfg)
    initial = _finish(
        machine,
        sp,
        axes,
        kp0,
        kf0,
        {a: 1.0 for a in axes},
        tool,
        tilt_deg,
        yaw_deg,
        config.estimator,
        config.friction,
        rst,
    )
    return res, initial


def _controller_record(rst, axes) -> dict[str, Any]:
    """The position controller a result was computed with (P + FFW, or the RST laws)."""
    if rst is None:
        return {"controller": "p+ffw"}
    from .gpc import rst_laws

    laws = rst_laws(rst, axes)
    return {
        "controller": "gpc",
        "rst": {
            a: {"r": list(map(float, r)), "s": list(map(float, s_)), "t": list(map(float, t_)), "t_first_power": tfp}
            for a, (r, s_, t_, tfp) in laws.items()
        },
    }


#: The parameters, result and warning of OGA(a) and OGA(b) (one text for both).
_OGA_DOC = _DOCS.fill("""
    Parameters
    ----------
    %(inputs)s
    fixed_axes : sequence of str
        Axes that keep their initial gains.
    initial_kp, initial_kf : mapping of str to float, optional
        Initial gains (2.45), K^P in m/min/mm (rotary rad/min/mrad), K^F
        unitless; absent axes take Table 3.2's (else the machine's nominal ones).
    %(config)s
    %(rst)s

    %(returns)s

    Warns
    -----
    WorseThanInitialWarning
        When the result's mean |ε_C| (µm) is above that of its initial gains
        (``config.fallback=True`` then returns the initial schedule).
    """)


def _oga_variant(variant: str, default_gains: str, summary: str):
    """The public function of OGA(``variant``): one signature and one docstring
    for both variants, which differ in the search and the default gains case."""

    def search(
        machine: Machine,
        setpoints: pl.DataFrame | Setpoints,
        gains: str = default_gains,
        tool: Tool | None = None,
        tilt_deg: float = 5.0,
        yaw_deg: float = 0.0,
        axes: Sequence[str] | None = None,
        *,
        fixed_axes: Sequence[str] = (),
        initial_kp: Mapping[str, float] | None = None,
        initial_kf: Mapping[str, float] | None = None,
        config: OgaConfig = OgaConfig(),
        rst: Any = None,
    ) -> SearchResult:
        def search_with(cfg: OgaConfig) -> tuple[SearchResult, tuple]:
            return _search_oga(
                variant,
                machine,
                setpoints,
                gains,
                tool,
                tilt_deg,
                yaw_deg,
                axes,
                tuple(fixed_axes),
                initial_kp,
                initial_kf,
                cfg,
                rst,
            )

        return _run_oga(variant, config, search_with)

    search.__name__ = search.__qualname__ = f"oga_{variant}"
    search.__doc__ = summary + _OGA_DOC
    return search


oga_a = _oga_variant(
    "a",
    "kf",
    """OGA(a) (§2.3.6.1): Algorithm 1 horizons from the reference curvature,
    template (2.46)-(2.49) with k_l, amplitude grid U_a (2.51) with p0 and T0.
    ``rst``: run the GPC/RST position controller instead of P + FFW (gains="global" only).
""",
)

oga_b = _oga_variant(
    "b",
    "both",
    """OGA(b) (§2.3.6.2): fixed horizon N, first-step candidates W_a (2.60),
    keep the first gain (2.61), recede by one sample.
    ``rst``: run the GPC/RST position controller instead of P + FFW (gains="global" only).
""",
)


@_DOCS
def fixed(
    machine: Machine,
    setpoints: pl.DataFrame | Setpoints,
    kp: Mapping[str, float] | None = None,
    kf: Mapping[str, float] | None = None,
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    axes: Sequence[str] | None = None,
    config: OgaConfig = OgaConfig(),
    rst: Any = None,
    kglobal: float = 1.0,
) -> SearchResult:
    """Evaluate given fixed gains (no search), e.g. Table 3.2's or Table 3.3's.
    With ``rst`` the GPC/RST position controller runs instead of P + FFW, with
    the constant ``kglobal`` after it (``kp``/``kf`` must not be given): the
    reference case f2a of Table 4.3 at K^global = 1.

    Parameters
    ----------
    %(target)s
    kp, kf : mapping of str to float, optional
        The fixed gains, K^P in m/min/mm (rotary rad/min/mrad), K^F unitless;
        absent axes take Table 3.2's (else the machine's nominal ones).
    %(pose)s
    %(axes)s
    %(config)s
    %(rst)s
    kglobal : float
        Constant K^global after the RST controller (unitless).

    %(returns)s
    """
    tool = tool or Tool.ball(5.0)
    sp = Setpoints.of(setpoints, machine.axes)
    axes = sp.search_axes(axes)
    if rst is not None and (kp is not None or kf is not None):
        raise ValueError("the RST (GPC) position controller has no K^P or K^F: do not pass `kp`/`kf` with `rst`")
    kp0, kf0 = _gain_maps(machine, axes, kp, kf)
    t0 = time.perf_counter()
    schedule, response, ce, summary, util = _finish(
        machine,
        sp,
        axes,
        kp0,
        kf0,
        {a: float(kglobal) for a in axes},
        tool,
        tilt_deg,
        yaw_deg,
        config.estimator,
        config.friction,
        rst,
    )
    if rst is not None:
        kp0, kf0 = {}, {}
    # Nothing is searched: the result is its own initial schedule.
    counts = {"initial_mean_abs_um": float(summary["mean_abs_um"]), "vs_initial": 0.0, "fallback": False}
    return SearchResult(
        "fixed",
        "fixed",
        schedule,
        response,
        ce,
        summary,
        util,
        counts,
        time.perf_counter() - t0,
        {
            "kp": kp0,
            "kf": kf0,
            "kglobal": float(kglobal),
            "tool": asdict(tool),
            "tilt_deg": tilt_deg,
            "yaw_deg": yaw_deg,
            **_cfg(config),
            **_machine_record(machine),
            **_controller_record(rst, axes),
        },
    )


@_DOCS
def optimise(
    machine: Machine,
    setpoints: pl.DataFrame | Setpoints,
    gains: str = "kf",
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    axes: Sequence[str] | None = None,
    *,
    warm_start: SearchResult | None = None,
    knots: int = 100,
    placement: str = "time",
    transition: int | None = None,
    reversal_knots: int = 8,
    reversal_spacing: int | None = None,
    step: float = 0.1,
    min_step: float = 1e-4,
    max_evaluations: int = 200_000,
    refine: int = 0,
    refine_fraction: float = 1.0,
    min_gap: int = 2,
    stages: int = 3,
    level_step: float = 0.5,
    early_min_step: float = 3e-3,
    stage_step: float = 0.5,
    expand: float = 1.0,
    screen: float = 1e-6,
    rule: str = "per_sample",
    neighbourhood: int = 2,
    objective: str = "mean_abs",
    smooth: float = 0.0,
    fixed_axes: Sequence[str] = (),
    config: OgaConfig = OgaConfig(),
) -> SearchResult:
    """Whole-trajectory optimisation of smooth knot schedules (beyond the thesis; issue 8).

    Each tuned gain is the warm-start schedule plus a piecewise-constant offset
    with ``knots`` knots (``placement``: equal ``"arc"`` length or equal
    ``"time"``), joined by raised-cosine transitions of ``transition`` samples
    (capped by the knot spacing; default: 36 ms worth of samples), clipped to
    the admissible range.
    ``reversal_knots`` > 0 adds, at each velocity reversal of an axis's
    setpoints, that many knots every ``reversal_spacing`` samples (default:
    18 ms worth) from two
    spacings before the reversal: the short gain pulses that reduce the
    stick-slip error after a reversal. The offsets minimise the full-trajectory
    ``objective`` (``"mean_abs"``: mean |ε_C| (3.4); ``"mean_square"``: mean ε_C²)
    plus ``smooth`` · Σ (Δ offset / range width)² by a deterministic coordinate
    pattern search (Gauss-Seidel over the knots, four evaluated in parallel per
    round) with one step per knot (``step`` and ``min_step`` as fractions of the
    range width, at most ``max_evaluations`` trial evaluations). After
    convergence, ``refine`` times, the ``refine_fraction`` of knot intervals
    with the largest error are split (no interval shorter than ``min_gap``
    samples) and the search restarts with the step times ``level_step``.
    ``stages`` > 1 runs that many knot layouts in turn: stage L starts from the
    schedule stage L-1 ended with, with ``knots``·2^L fresh knots (at most
    n / ``min_gap``) at zero offset; the constraint allowance stays the warm
    start's throughout, so a later stage never admits more than the first.
    The knot table's ``stage`` column tells the layouts apart (each stage's
    offsets are relative to the schedule it started from).

    ``screen`` > 0 shortens each trial's re-simulation: it stops once the
    drive state is within ``screen`` (mm or deg, rad/s, A, V) of the stored
    one instead of bit-identical; an accepted move is applied exactly and
    re-checked against the rule and the objective (undone if either fails;
    ``counts["screen_undone"]``), so the result is exact and admissible and
    only the choice of moves is approximate. ``screen=0``: exact trials.

    Constraints (2.29)-(2.38), hard: ``rule="per_sample"`` admits a schedule iff
    at every sample each utilisation is <= max(1, the warm start's worst over
    +-``neighbourhood`` samples). The default, 2, is half the (2.30) jerk
    stencil: a stick-slip spike may shift by the sample or two that a gain
    change moves the breakaway, no higher than the warm start's spike, and the
    plain limit holds wherever the warm start respects it within 2 samples.
    ``neighbourhood=0`` is the strict rule (freeform_5axis: -73.0 % below r0 at
    convergence, against -80.6 % with 2);
    ``rule="reversal"`` is the per-sample rule except that, inside each run of
    reversal instants of the warm start's response (a velocity zero or sign
    change plus the friction settling time, as for K^F,max (2.42)), a
    kinematic limit the warm start violates in that run may be reached
    anywhere in the run up to the warm start's worst there (a stick-slip spike
    whose timing moves with the gains); currents stay per sample.
    ``rule="whole"`` compares with the warm start's worst over the trajectory.

    ``warm_start`` (an r0, OGA(a) or OGA(b) result on the same setpoints) gives
    the base schedule; default: Table 3.2's gains. The result is never worse
    than the warm start. ``counts`` holds the knot table, the measured drive
    memory (samples until a re-simulated state is bit-identical to the stored
    one again) and the search statistics.

    Parameters
    ----------
    %(inputs)s
    warm_start : SearchResult, optional
        The base schedule (default: Table 3.2's gains).
    knots : int
        Knots per tuned gain.
    placement : {"time", "arc"}
        Knots at equal time or equal arc length.
    transition : int, optional
        Raised-cosine transition, samples.
    reversal_knots : int
        Extra knots at each velocity reversal.
    reversal_spacing : int, optional
        Spacing of the reversal knots, samples.
    step, min_step : float
        Initial and smallest pattern step, fractions of the gain range width.
    max_evaluations : int
        Largest number of trial evaluations.
    refine : int
        Refinement rounds.
    refine_fraction : float
        Fraction of knot intervals split per refinement.
    min_gap : int
        Shortest knot interval, samples.
    stages : int
        Knot layouts run in turn.
    level_step : float
        Step factor of each refinement.
    early_min_step : float
        Convergence step of every stage but the last, fraction of the range
        width (3e-3; 0: ``min_step``); a coarser one leaves more of the budget
        to the last, finest stage.
    stage_step : float
        Stage L starts with the step ``step * stage_step**L``, in (0, 1] (0.5).
    expand : float
        Step growth after a successful move.
    screen : float
        Early-stop tolerance of a trial's re-simulation (mm or deg, rad/s, A, V); 0: exact trials.
    rule : {"per_sample", "reversal", "whole"}
        Constraint rule against the warm start.
    neighbourhood : int
        Samples either side of each sample for ``rule="per_sample"`` (2; 0: strict).
    objective : {"mean_abs", "mean_square"}
        mean |ε_C| (3.4) or mean ε_C².
    smooth : float
        Weight of the smoothness penalty (unitless).
    fixed_axes : sequence of str
        Axes that keep the warm start's gains.
    %(config)s

    %(returns)s
    """
    if gains not in GAIN_CASES:
        raise ValueError(f"`gains` must be one of {GAIN_CASES}, got {gains!r}")
    tool = tool or Tool.ball(5.0)
    sp = Setpoints.of(setpoints, machine.axes)
    q, te = sp.q, sp.te
    axes = sp.search_axes(axes)
    sp.check_limits(machine.limits_internal, axes)
    n = len(q)
    if warm_start is not None:
        sch = warm_start.schedule
        missing = [c for a in axes for c in (f"kp_{a}", f"kf_{a}", f"kg_{a}") if c not in sch.columns]
        if missing or sch.height != n:
            raise ValueError(
                f"`warm_start` does not match these setpoints (missing {missing}, {sch.height} vs {n} samples)"
            )
        warm = [
            np.ascontiguousarray(sch.select(f"kp_{a}", f"kf_{a}", f"kg_{a}").to_numpy(), dtype=np.float64) for a in axes
        ]
    else:
        kp0, kf0 = _gain_maps(machine, axes, None, None)
        warm = [np.tile([kp0[a], kf0[a], 1.0], (n, 1)).astype(np.float64) for a in axes]
    # Durations of the defaults (measured at Te = 6 ms: 6 and 3 samples) kept at any Te.
    transition = max(1, round(0.036 / te)) if transition is None else transition
    reversal_spacing = max(1, round(0.018 / te)) if reversal_spacing is None else reversal_spacing
    s = sp.frame["s"].to_numpy() if "s" in sp.frame.columns else np.arange(n, dtype=np.float64)
    ref = _reference(machine, sp, tool, tilt_deg, yaw_deg, config.estimator)
    kg_ranges = [_kglobal_range(machine, a, float(w[0, 0]), float(w[0, 1]), config) for a, w in zip(axes, warm)]
    options = {
        "knots": knots,
        "placement": placement,
        "transition": transition,
        "reversal_knots": reversal_knots,
        "reversal_spacing": reversal_spacing,
        "step": step,
        "min_step": min_step,
        "max_evaluations": max_evaluations,
        "refine": refine,
        "refine_fraction": refine_fraction,
        "min_gap": min_gap,
        "stages": stages,
        "level_step": level_step,
        "early_min_step": early_min_step,
        "stage_step": stage_step,
        "expand": expand,
        "screen": screen,
        "rule": rule,
        "neighbourhood": neighbourhood,
        "objective": objective,
        "smooth": smooth,
    }
    t0 = time.perf_counter()
    out = _run_core(
        "whole-trajectory optimisation",
        _core.search_optimise,
        machine._core,
        ref,
        te,
        q,
        [float(v) for v in s],
        list(axes),
        ["none" if a in fixed_axes else gains for a in axes],
        warm,
        np.array([machine.kp_range(a) for a in axes]),
        np.array([machine.kf_range(a) for a in axes]),
        np.array(kg_ranges, dtype=np.float64),
        **options,
        friction=config.friction,
    )
    wall = time.perf_counter() - t0
    kp = dict(zip(axes, out["kp"]))
    kf = dict(zip(axes, out["kf"]))
    kg = dict(zip(axes, out["kg"]))
    schedule, response, ce, summary, util = _finish(
        machine, sp, axes, kp, kf, kg, tool, tilt_deg, yaw_deg, config.estimator, config.friction
    )
    for a, x in zip(axes, out["x"]):
        if not np.array_equal(np.asarray(x), response[a].to_numpy()):
            raise RuntimeError(f"internal error: optimised trajectory of axis {a} differs from its re-simulation")
    names = ("kp", "kf", "kg")
    sched = {"kp": kp, "kf": kf, "kg": kg}
    knot_table = []
    for st, a, w, samples, offsets in zip(
        out["knot_stages"], out["knot_axes"], out["knot_which"], out["knot_samples"], out["knot_values"]
    ):
        col = np.asarray(sched[names[w]][axes[a]])
        for j, (k, off) in enumerate(zip(samples, offsets)):
            # The gain the knot holds once its transition is over (or at the next knot).
            nxt = samples[j + 1] - 1 if j + 1 < len(samples) else n - 1
            held = float(col[min(int(k) + transition, nxt)])
            knot_table.append(
                {
                    "stage": st,
                    "axis": axes[a],
                    "gain": names[w],
                    "knot": j,
                    "sample": int(k),
                    "offset": float(off),
                    "value": held,
                }
            )
    counts = {k: out[k] for k in ("evaluations", "iterations", "accepted", "inadmissible", "levels", "screen_undone")}
    counts["inadmissible_by"] = dict(zip(("v", "a", "j", "i", "di"), out["violated"]))
    counts.update(
        {
            "initial_metric": out["initial_metric"],
            "metric": out["metric"],
            "knots": knot_table,
            "memory_samples": dict(out["memory"]),
            "history": list(out["history"]),
        }
    )
    if objective == "mean_abs":
        counts.update(
            {
                "initial_metric_um": out["initial_metric"] * 1000.0,
                "metric_um": out["metric"] * 1000.0,
                "history_um": [h * 1000.0 for h in out["history"]],
            }
        )
    cfg = {
        **options,
        "warm_start": None if warm_start is None else warm_start.method,
        "warm_start_gains": None if warm_start is None else warm_start.gains,
        "tool": asdict(tool),
        "tilt_deg": tilt_deg,
        "yaw_deg": yaw_deg,
        "axes": list(axes),
        "fixed_axes": list(fixed_axes),
        **_cfg(config),
        **_machine_record(machine),
    }
    res = SearchResult("optimise", gains, schedule, response, ce, summary, util, counts, wall, cfg)
    initial = _finish(
        machine,
        sp,
        axes,
        {a: w[:, 0] for a, w in zip(axes, warm)},
        {a: w[:, 1] for a, w in zip(axes, warm)},
        {a: w[:, 2] for a, w in zip(axes, warm)},
        tool,
        tilt_deg,
        yaw_deg,
        config.estimator,
        config.friction,
    )
    return _against_initial(res, initial, config.fallback)
