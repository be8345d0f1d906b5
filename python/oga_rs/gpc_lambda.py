"""Best λ of the GPC reference response (thesis Ch.4 §3.3.2, Table 4.5).

"The reference response of GPC corresponds to the best value of λ in (4.7)
[…] achieved by the same manner as the best fixed gains": λ of each axis on a
grid (the thesis's [0.0001 : 0.0001 : 0.01]), the pair with the smallest mean
|ε_C| (3.4) of the *nonlinear* axes under the RST controllers, among the λ
whose RST loop meets the stability criterion (2.28) and whose response keeps
the kinematic and current limits (2.29)-(2.38).

As for the best fixed gains (ARCHITECTURE.md), each axis's candidates are
simulated once (axes are independent) and the per-axis trajectories are
combined for the contour error; every combination of admissible λ is
evaluated (exhaustive), ties (relative 1e-9 or 1 nm) to the lowest λ.

Constraints: a λ is inadmissible when its response exceeds a limit away from
the reversal instants (:func:`oga_rs.constraints.reversal_instants`); the
stick–slip spikes at reversals, which no controller setting removes, are
counted and reported, not held against λ (the K^F,max rule).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import product

import numpy as np
import numpy.typing as npt
import polars as pl

from .constraints import KINDS, reversal_instants, utilisation
from .gpc import RST, THESIS_LAMBDA_GRID, design, lambda_sweep, simulate_nonlinear
from .linear import _arr, _float, _int

__all__ = ["BestLambda", "best_lambda"]

#: Ties: relative tolerance and absolute one (mm, 1 nm) on the mean |ε_C|, as the searches.
TIE_RTOL, TIE_ATOL = 1e-9, 1e-6


@dataclass(frozen=True)
class BestLambda:
    """Result of :func:`best_lambda`.

    ``lam``: best λ per axis; ``rst``: its controllers; ``mean_abs_um``: ε̄ (3.4)
    of the best pair, µm; ``candidates``: per axis and λ, the margins of the
    RST loop, whether (2.28) and the limits hold (``stable_ok``, ``limits_ok``),
    the worst utilisation away from reversals (``worst_util``) and the number of
    reversal instants over a kinematic limit (``reversal_violations``);
    ``evaluations``: pairs whose contour error was computed; ``response``: the
    nonlinear response with the best pair.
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

    ``models``: axis → (a, b) of its position open loop A y = B u(t−1) at the
    setpoints' period (e.g. (4.10) for Y at 1 ms, with an exact integrator);
    ``c``, ``n1``, ``n2``, ``nu``: the rest of the design (Table 4.5);
    ``lams``: the λ grid (default the thesis's 100 values). The part is
    simulated on the nonlinear drives (friction by default) with
    :func:`oga_rs.gpc.simulate_nonlinear`, K^global = 1; ε̄ as
    :func:`oga_rs.contour_error` + :func:`oga_rs.contour_summary`
    (``tool`` default ball r = 5 mm; tilt 0: the 3-axis part of Ch.4).

    ``ValueError`` when no λ of an axis is admissible or when the number of
    combinations exceeds ``max_evaluations``.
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
    lam = {a: float(lam_grid[i]) for a, i in zip(axes, best)}
    rst = {a: laws[a][i] for a, i in zip(axes, best)}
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
