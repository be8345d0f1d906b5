"""Contour error estimation (thesis §1.3, eq. (1.5)–(1.26), (2.20)–(2.23), (3.4)).

The actual tool contact point C_C is estimated from the actual tool positioning
(C_L, u) and compared with the reference C_C path:

* ``eps_c``  signed distance of the actual C_C to the reference C_C polyline, mm,
  by the three regions (1.18)–(1.20), sign (1.21): ``+`` under-cut, ``−`` over-cut
  (relative to the reference surface normal);
* ``eps_l``  distance of the actual C_L to the reference C_L polyline, mm (1.6);
* ``eps_u``  angle between the actual and the reference tool axis, deg (1.8);
* ``e_t``    tool tracking error ‖C_L^r − C_L^a‖ at the same instant, mm (1.5);
* ``cc_x, cc_y, cc_z`` the estimated actual contact point, mm (workpiece frame);
* ``segment`` reference sample index of the start of the matched C_C segment;
* flank milling (``flank_height=H``): ``eps_fl``, ``eps_fh``, ``eps_f`` (1.24)–(1.26), mm.

Feed vector estimators (of the reference path): ``"exact"`` (default) makes f
the tangent of the estimated C_C path (fixed point, over chords of at least
``min_chord`` mm, default 0.1); ``"thesis"`` is (1.10), f = tangent of the C_L
path, which biases the tilt by about r·κ·sin θt. The actual contact point uses
the actual tool axis and the reference feed at the ε_L foot point (no
differentiation of the actual path: robust to slow, stick–slip motion; a path
that follows the reference with a lag gets ε_C = 0). See the Rust docs of
``contour.rs`` for the exact rules.

All heavy work is in the Rust core (GIL released); nothing loops over samples here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl

from . import _core
from .setpoints import Setpoints
from .setpoints import cutting_of as _cutting_of

ContourReference = _core.ContourReference

__all__ = [
    "ContourReference",
    "Tool",
    "contour_error",
    "contour_error_cl",
    "contour_summary",
    "reference_contacts",
]

_JOINTS = ("X", "Y", "Z", "A", "C")


@dataclass(frozen=True)
class Tool:
    """Tool geometry of Fig 1.3.

    Build with :meth:`ball`, :meth:`toric`, :meth:`flat`.

    Parameters
    ----------
    kind : {"ball", "toric", "flat"}
        Hemispheric (radius ``r``), toric (outer radius ``R``, corner radius
        ``r``, 0 < r ≤ R) or cylindrical flat-end (radius ``R``).
    R : float
        Outer radius, mm.
    r : float
        Corner radius, mm (ball: r = R; flat: 0).
    """

    kind: str
    R: float
    r: float

    def __post_init__(self) -> None:
        # the core checks the kind and radii as it will use them ("cylindrical" is "flat")
        object.__setattr__(self, "kind", _core.tool_kind(str(self.kind), float(self.R), float(self.r)))

    @classmethod
    def ball(cls, r: float) -> Tool:
        """Hemispheric tool of radius ``r`` mm, (1.1)."""
        return cls("ball", float(r), float(r))

    @classmethod
    def toric(cls, R: float, r: float) -> Tool:
        """Toric tool, outer radius ``R`` and corner radius ``r`` mm, (1.2)–(1.3)."""
        return cls("toric", float(R), float(r))

    @classmethod
    def flat(cls, R: float) -> Tool:
        """Cylindrical (flat-end) tool of radius ``R`` mm, (1.4)."""
        return cls("flat", float(R), 0.0)


def _rows(a: Any, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ValueError(f"`{name}` must have shape (N, 6) [x, y, z, i, j, k], got {arr.shape}")
    return arr


def _reference(ref_clu: np.ndarray, tool: Tool, tilt_deg: float, yaw_deg: float, estimator: str, **opts: Any):
    if not isinstance(tool, Tool):
        raise ValueError(f"`tool` must be an oga_rs.Tool (Tool.ball(r), Tool.toric(R, r), Tool.flat(R)), got {tool!r}")
    return _core.ContourReference(
        ref_clu, tool.kind, tool.R, tool.r, float(tilt_deg), float(yaw_deg), estimator=str(estimator), **opts
    )


def contour_error_cl(
    ref_clu: Any,
    act_clu: Any,
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    estimator: str = "exact",
    *,
    flank_height: float | None = None,
    window_back: int = 100,
    window_ahead: int = 100,
    min_step: float = 1e-6,
    min_chord: float = 0.1,
    max_feed_angle_deg: float = 45.0,
    drop_standstill: bool = False,
    cutting: Any = None,
) -> pl.DataFrame:
    """Per-sample contour errors from reference and actual (C_L, u) paths.

    Reference standstill samples are an error unless ``drop_standstill=True``
    merges them.

    Parameters
    ----------
    ref_clu, act_clu : array_like
        (N, 6) arrays [x, y, z, i, j, k] in the workpiece frame (mm, unit tool
        axis), sampled at the same instants.
    tool : Tool, optional
        The tool (default ``Tool.ball(5)``, mm).
    tilt_deg : float
        Tilt angle θt in (−90, 90), deg.
    yaw_deg : float
        Yaw angle θn, deg.
    estimator : {"exact", "thesis"}
        Feed-vector estimator of the reference: "exact" (tangent of the C_C path) or "thesis" ((1.10)).
    flank_height : float, optional
        Height of the flank contact line above the tool tip, mm (adds the flank
        errors ``eps_fl, eps_fh, eps_f``).
    window_back, window_ahead : int
        Reference window behind / ahead of the sample, samples (N^b of (2.22)).
    min_step : float
        Reference C_L step below which it stands still, mm.
    min_chord : float
        Shortest chord of the exact estimator's tangent, mm.
    max_feed_angle_deg : float
        Not used any more (kept for compatibility), deg.
    drop_standstill : bool
        Merge reference standstill samples instead of raising.
    cutting : array_like of bool, optional
        Per sample, does the reference cut there (default: all); the
        setpoints' ``motion`` column gives it (:func:`contour_error`).

    Returns
    -------
    polars.DataFrame
        ``eps_c`` (contour error (1.18)–(1.21), mm), ``eps_l`` (mm, (1.6)),
        ``eps_u`` (deg, (1.8)), ``e_t`` (tracking error (1.5), mm),
        ``cc_x, cc_y, cc_z`` (actual contact point, mm) and ``segment`` (sample
        index); + ``eps_fl, eps_fh, eps_f`` (mm, (1.24)–(1.26)) with ``flank_height``;
        ``cutter_bound`` (mm: for ball tools the distance of the actual ball
        centre C_L + r·u from the reference ball-centre path near the ε_L foot
        point, plus 1 µm: the most the cutter can have moved its contact; NaN
        for toric and flat tools), ``flagged`` (|ε_C| above ``cutter_bound``:
        an estimate the cutter cannot produce, seen at corners, exact stops and
        reorientations) and ``cutting``. :func:`contour_summary` and the
        searches count non-cutting samples as 0 and a flagged sample as its
        bound.
    """
    tool = Tool.ball(5.0) if tool is None else tool
    ref = _rows(ref_clu, "ref_clu")
    act = _rows(act_clu, "act_clu")
    if ref.shape[0] != act.shape[0]:
        raise ValueError(
            f"`act_clu` has {act.shape[0]} samples but `ref_clu` has {ref.shape[0]}: both must be sampled at the same instants"
        )
    cut = np.ones(ref.shape[0], dtype=bool) if cutting is None else np.asarray(cutting, dtype=bool).reshape(-1)
    if cut.shape[0] != ref.shape[0]:
        raise ValueError(f"`cutting` has {cut.shape[0]} values for {ref.shape[0]} samples")
    r = _reference(
        ref,
        tool,
        tilt_deg,
        yaw_deg,
        estimator,
        window_back=int(window_back),
        window_ahead=int(window_ahead),
        min_step=float(min_step),
        min_chord=float(min_chord),
        max_feed_angle_deg=float(max_feed_angle_deg),
        drop_standstill=bool(drop_standstill),
        flank_height=None if flank_height is None else float(flank_height),
        cutting=None if cutting is None else cut,
    )
    df = _frame(r.evaluate(act))
    bound = np.asarray(r.cutter_bounds(act))
    flagged = np.abs(df["eps_c"].to_numpy()) > bound  # NaN bound: never flagged
    return df.with_columns(pl.Series("cutter_bound", bound), pl.Series("flagged", flagged), pl.Series("cutting", cut))


def _frame(d: dict) -> pl.DataFrame:
    cc = d["cc"]
    cols = {
        "eps_c": d["eps_c"],
        "eps_l": d["eps_l"],
        "eps_u": d["eps_u"],
        "e_t": d["e_t"],
        "cc_x": cc[:, 0],
        "cc_y": cc[:, 1],
        "cc_z": cc[:, 2],
        "segment": d["segment"],
    }
    for k in ("eps_fl", "eps_fh", "eps_f"):
        if k in d:
            cols[k] = d[k]
    return pl.DataFrame(cols)


def reference_contacts(
    ref_clu: Any,
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    estimator: str = "exact",
    **opts: Any,
) -> pl.DataFrame:
    """Estimated reference contact points per sample (the validation of Fig 1.20).

    Parameters
    ----------
    ref_clu : array_like
        (N, 6) reference [x, y, z, i, j, k] (mm, unit tool axis).
    tool : Tool, optional
        The tool (default ``Tool.ball(5)``, mm).
    tilt_deg, yaw_deg : float
        Tool orientation θt, θn, deg.
    estimator : {"exact", "thesis"}
        Feed-vector estimator of the reference: "exact" (tangent of the C_C path) or "thesis" ((1.10)).
    **opts
        Options of :func:`contour_error_cl` (``window_back``, ``min_step``, ...).

    Returns
    -------
    polars.DataFrame
        ``cc_x, cc_y, cc_z`` (contact point, mm), ``n_*`` (unit surface normal),
        ``f_*`` (unit feed vector) and ``tilt_deg`` (the tilt recovered from
        (n, u), deg).
    """
    tool = Tool.ball(5.0) if tool is None else tool
    r = _reference(_rows(ref_clu, "ref_clu"), tool, tilt_deg, yaw_deg, estimator, **opts)
    d = r.contacts()
    out = {}
    for key in ("cc", "n", "f"):
        for j, ax in enumerate("xyz"):
            out[f"{key}_{ax}"] = d[key][:, j]
    out["tilt_deg"] = d["tilt_deg"]
    return pl.DataFrame(out)


def _joints(df: Any, name: str, joints: tuple[str, ...] = _JOINTS) -> np.ndarray:
    if not isinstance(df, pl.DataFrame):
        raise ValueError(f"`{name}` must be a polars DataFrame with columns {', '.join(joints)}")
    missing = [c for c in joints if c not in df.columns]
    if missing:
        raise ValueError(f"`{name}` lacks the joint column(s) {', '.join(missing)}")
    q = np.ascontiguousarray(df.select(joints).to_numpy().astype(np.float64))
    bad = ~np.isfinite(q)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"`{name}` column {joints[col]} at sample {row}: non-finite value")
    return q


def default_window(te: float) -> int:
    """Reference window (2.21)-(2.22) in samples: N^b = 100 at Te = 6 ms is
    0.6 s of motion; keep those 0.6 s at other periods (600 samples at 1 ms),
    so that a lagging tool is still matched against the right part of the path."""
    return max(100, int(round(0.6 / te))) if te > 0 else 100


def contour_error(
    machine: Any,
    setpoints: pl.DataFrame | Setpoints,
    response: pl.DataFrame,
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    estimator: str = "exact",
    **options: Any,
) -> pl.DataFrame:
    """Per-sample contour errors of a simulated response against its setpoints.

    Both joint tables are mapped to (C_L, u) with the machine's forward
    kinematics (:func:`oga_rs.kinematics.fkt`) and passed to
    :func:`contour_error_cl`; standstill samples of the setpoints are merged
    (``drop_standstill=True`` unless given); samples whose setpoint
    ``motion`` is not "feed" (rapids, retracts) are marked non-cutting.

    Parameters
    ----------
    machine : Machine
        The machine (its kinematics).
    setpoints, response : polars.DataFrame (setpoints also :class:`oga_rs.setpoints.Setpoints`)
        Joint columns ``X, Y, Z`` (mm) and the rotary axes ``A, C`` (``B, C``
        on a B/C machine, :attr:`oga_rs.Machine.axes`; deg) sampled at the same
        instants (``t``, s, sets the default window; extra columns are ignored).
    tool : Tool, optional
        The tool (default ``Tool.ball(5)``, mm).
    tilt_deg, yaw_deg : float
        Tool orientation θt, θn, deg.
    estimator : {"exact", "thesis"}
        Feed-vector estimator of the reference: "exact" (tangent of the C_C path) or "thesis" ((1.10)).
    **options
        Options of :func:`contour_error_cl`.

    Returns
    -------
    polars.DataFrame
        ``eps_c, eps_l, e_t, cc_x, cc_y, cc_z`` (mm), ``eps_u`` (deg),
        ``segment``, ``cutter_bound`` (mm), ``flagged`` and ``cutting`` (see
        :func:`contour_error_cl`).
    """
    from .kinematics import _axes_of

    joints = _axes_of(machine)
    if isinstance(setpoints, Setpoints):
        qr = Setpoints.of(setpoints, joints).q
        setpoints = setpoints.frame
    else:
        qr = _joints(setpoints, "setpoints", joints)
    qa = _joints(response, "response", joints)
    if qr.shape[0] != qa.shape[0]:
        raise ValueError(
            f"`response` has {qa.shape[0]} samples but `setpoints` has {qr.shape[0]}: both must be sampled at the same instants"
        )
    try:
        from .kinematics import fkt
    except ImportError as e:  # pragma: no cover - depends on the kinematics module being present
        raise RuntimeError("oga_rs.kinematics.fkt is not available in this build") from e
    ref = fkt(machine, qr)
    act = fkt(machine, qa)
    options.setdefault("drop_standstill", True)
    if "cutting" not in options:
        options["cutting"] = _cutting_of(setpoints)
    if "t" in setpoints.columns and setpoints.height > 1:
        w = default_window(float(setpoints["t"][1] - setpoints["t"][0]))
        options.setdefault("window_back", w)
        options.setdefault("window_ahead", w)
    return contour_error_cl(ref, act, tool, tilt_deg, yaw_deg, estimator, **options)


def contour_summary(df: pl.DataFrame, column: str = "eps_c", bins: int = 50) -> dict[str, Any]:
    """Summary of a contour-error column.

    Parameters
    ----------
    df : polars.DataFrame
        Per-sample errors in mm (:func:`contour_error`).
    column : str
        The column to summarise (``"eps_c"``: the contour error).
    bins : int
        Number of histogram bins.

    Returns
    -------
    dict
        ``mean_abs_um`` (the ε̄ of (3.4)), ``rms_um``, ``max_abs_um``,
        ``max_undercut_um`` (largest positive), ``max_overcut_um`` (most
        negative), percentiles of |ε| ``p50_um, p90_um, p95_um, p99_um`` (all
        µm), ``n`` (samples) and a histogram of ε (``hist_counts``,
        ``hist_edges_um`` in µm); ``eps_l_mean_um`` and ``e_t_mean_um`` (µm) when
        those columns are present. With the columns of :func:`contour_error`
        the statistics of ``eps_c`` are over the cutting samples only
        (``n_non_cutting`` left out), a flagged sample counting as its
        ``cutter_bound`` with the sign of ε_C (the most the cutter can have
        produced; ``n_flagged`` of them).
    """
    if column not in df.columns:
        raise ValueError(f"`df` has no column {column!r}")
    e = df.get_column(column).to_numpy().astype(np.float64)
    n_flagged = n_non_cutting = 0
    if column == "eps_c":
        keep = np.ones(e.shape[0], dtype=bool)
        if "cutting" in df.columns:
            keep = df["cutting"].to_numpy().astype(bool)
            n_non_cutting = int((~keep).sum())
        if "flagged" in df.columns and "cutter_bound" in df.columns:
            fl = df["flagged"].to_numpy().astype(bool) & keep
            n_flagged = int(fl.sum())
            e = np.where(fl, np.copysign(df["cutter_bound"].to_numpy(), e), e)
        e = e[keep]
    e = e[np.isfinite(e)]
    um = 1e3
    if e.size == 0:
        raise ValueError(f"column {column!r} has no finite value")
    a = np.abs(e)
    p = np.percentile(a, [50, 90, 95, 99])
    counts, edges = np.histogram(e * um, bins=bins)
    out: dict[str, Any] = {
        "n": int(e.size),
        "mean_abs_um": float(a.mean() * um),
        "rms_um": float(np.sqrt(np.mean(e * e)) * um),
        "max_abs_um": float(a.max() * um),
        "max_undercut_um": float(max(e.max(), 0.0) * um),
        "max_overcut_um": float(min(e.min(), 0.0) * um),
        "p50_um": float(p[0] * um),
        "p90_um": float(p[1] * um),
        "p95_um": float(p[2] * um),
        "p99_um": float(p[3] * um),
        "hist_counts": counts,
        "hist_edges_um": edges,
    }
    if column == "eps_c":
        out["n_flagged"] = n_flagged
        out["n_non_cutting"] = n_non_cutting
        for extra in ("eps_l", "e_t"):
            if extra in df.columns:
                out[f"{extra}_mean_um"] = float(df.get_column(extra).mean() * um)  # pyright: ignore[reportOperatorIssue, reportArgumentType]
    return out
