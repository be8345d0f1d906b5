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
    """Tool geometry of Fig 1.3, mm.

    ``kind`` is ``"ball"`` (radius ``r``), ``"toric"`` (outer radius ``R``,
    corner radius ``r``, 0 < r ≤ R) or ``"flat"`` (cylindrical, radius ``R``).
    Build with :meth:`ball`, :meth:`toric`, :meth:`flat`.
    """

    kind: str
    R: float
    r: float

    def __post_init__(self) -> None:
        if self.kind not in ("ball", "toric", "flat"):
            raise ValueError(f"tool kind must be 'ball', 'toric' or 'flat', got {self.kind!r}")
        for name in ("R", "r"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"tool.{name} must be finite, got {v}")
        if self.kind in ("ball", "toric") and not self.r > 0:
            raise ValueError(f"tool.r must be > 0 mm, got {self.r}")
        if not self.R > 0:
            raise ValueError(f"tool.R must be > 0 mm, got {self.R}")
        if self.r > self.R:
            raise ValueError(f"tool.r = {self.r} mm exceeds tool.R = {self.R} mm")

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
) -> pl.DataFrame:
    """Per-sample contour errors from reference and actual (C_L, u) paths.

    ``ref_clu``, ``act_clu``: (N, 6) arrays [x, y, z, i, j, k] in the workpiece
    frame (mm, unit tool axis), sampled at the same instants. ``tool`` defaults
    to ``Tool.ball(5)``; ``tilt_deg`` θt in (−90, 90), ``yaw_deg`` θn, degrees.
    ``window_back`` is the N^b cap of (2.22); ``min_step`` (mm) the reference
    C_L step below which it stands still; reference standstill samples are an
    error unless ``drop_standstill=True`` merges them. ``min_chord`` (mm) is the
    shortest chord of the exact estimator's tangent; ``max_feed_angle_deg`` is
    no longer used (kept for compatibility).
    Returns a DataFrame with ``eps_c, eps_l, eps_u, e_t, cc_x, cc_y, cc_z, segment``
    (+ ``eps_fl, eps_fh, eps_f`` with ``flank_height``).
    """
    tool = Tool.ball(5.0) if tool is None else tool
    ref = _rows(ref_clu, "ref_clu")
    act = _rows(act_clu, "act_clu")
    if ref.shape[0] != act.shape[0]:
        raise ValueError(
            f"`act_clu` has {act.shape[0]} samples but `ref_clu` has {ref.shape[0]}: both must be sampled at the same instants"
        )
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
    )
    return _frame(r.evaluate(act))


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
    """Estimated reference contact points per sample: ``cc_*``, normals ``n_*``,
    feed vectors ``f_*`` and the tilt recovered from (n, u), ``tilt_deg``
    (the validation of Fig 1.20)."""
    tool = Tool.ball(5.0) if tool is None else tool
    r = _reference(_rows(ref_clu, "ref_clu"), tool, tilt_deg, yaw_deg, estimator, **opts)
    d = r.contacts()
    out = {}
    for key in ("cc", "n", "f"):
        for j, ax in enumerate("xyz"):
            out[f"{key}_{ax}"] = d[key][:, j]
    out["tilt_deg"] = d["tilt_deg"]
    return pl.DataFrame(out)


def _joints(df: Any, name: str) -> np.ndarray:
    if not isinstance(df, pl.DataFrame):
        raise ValueError(f"`{name}` must be a polars DataFrame with columns {', '.join(_JOINTS)}")
    missing = [c for c in _JOINTS if c not in df.columns]
    if missing:
        raise ValueError(f"`{name}` lacks the joint column(s) {', '.join(missing)}")
    q = np.ascontiguousarray(df.select(_JOINTS).to_numpy().astype(np.float64))
    bad = ~np.isfinite(q)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"`{name}` column {_JOINTS[col]} at sample {row}: non-finite value")
    return q


def default_window(te: float) -> int:
    """Reference window (2.21)-(2.22) in samples: N^b = 100 at Te = 6 ms is
    0.6 s of motion; keep those 0.6 s at other periods (600 samples at 1 ms),
    so that a lagging tool is still matched against the right part of the path."""
    return max(100, int(round(0.6 / te))) if te > 0 else 100


def contour_error(
    machine: Any,
    setpoints: pl.DataFrame,
    response: pl.DataFrame,
    tool: Tool | None = None,
    tilt_deg: float = 5.0,
    yaw_deg: float = 0.0,
    estimator: str = "exact",
    **options: Any,
) -> pl.DataFrame:
    """Per-sample contour errors of a simulated response against its setpoints.

    ``setpoints`` and ``response`` are DataFrames with joint columns
    ``X, Y, Z, A, C`` (mm, deg) sampled at the same instants (extra columns are
    ignored). Both are mapped to (C_L, u) with the machine's forward kinematics
    (:func:`oga_rs.kinematics.fkt`) and passed to :func:`contour_error_cl`;
    standstill samples of the setpoints are merged (``drop_standstill=True``
    unless given). Columns: ``eps_c, eps_l, eps_u, e_t, cc_x, cc_y, cc_z, segment``.
    """
    qr = _joints(setpoints, "setpoints")
    qa = _joints(response, "response")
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
    if "t" in setpoints.columns and setpoints.height > 1:
        w = default_window(float(setpoints["t"][1] - setpoints["t"][0]))
        options.setdefault("window_back", w)
        options.setdefault("window_ahead", w)
    return contour_error_cl(ref, act, tool, tilt_deg, yaw_deg, estimator, **options)


def contour_summary(df: pl.DataFrame, column: str = "eps_c", bins: int = 50) -> dict[str, Any]:
    """Summary of a contour-error column (mm in the frame, µm in the result):
    ``mean_abs_um`` (the ε̄ of (3.4)), ``rms_um``, ``max_abs_um``,
    ``max_undercut_um`` (largest positive), ``max_overcut_um`` (most negative),
    percentiles of |ε| ``p50_um, p90_um, p95_um, p99_um``, ``n`` and a histogram
    of ε (``hist_counts``, ``hist_edges_um``). ``eps_l`` and ``e_t`` means are
    added when present."""
    if column not in df.columns:
        raise ValueError(f"`df` has no column {column!r}")
    e = df.get_column(column).to_numpy().astype(np.float64)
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
        for extra in ("eps_l", "e_t"):
            if extra in df.columns:
                out[f"{extra}_mean_um"] = float(df.get_column(extra).mean() * um)
    return out
