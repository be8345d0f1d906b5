"""Result reports: PNG figures and a self-contained HTML page (``oga report``).

The views are those of the thesis's Ch.3 (and the OGA-GUI's result pages, Ch.4 §4):

* ``fig3_7_path.png`` - curvature of the reference C_L path, feedrate and
  contour error ε_C along the path (Fig 3.7);
* ``fig3_13_gains_<case>.png`` - gain schedules K^P, K^F, K^global per axis,
  with OGA(a)'s horizon starts (Algorithm 1) as vertical lines (Figs 3.13, 3.14);
* ``fig3_15_kinematics_<case>.png`` - axis velocity, acceleration and jerk
  against ±V^max, ±A^max, ±J^max (Figs 3.15, 3.16);
* ``fig3_18_currents_<case>.png`` - per-sample maximum motor current against
  f(V_m)/K_t (2.36) and the current increment ΔI against k_I·I^n (2.38) (Fig 3.18);
* ``fig3_21_compare.png`` - feedrate, tracking error per axis and contour error
  of every case (Figs 3.21, 3.22);
* ``fig3_24b_hist.png`` - histograms of ε_C (Fig 3.24b);
* ``fig3_24a_contour3d_<case>.png`` - ε_C coloured along the C_C path (Fig 3.24a);
* ``fig3_5_nichols.png`` - Black–Nichols plot of the identified position open
  loop K^P·G(z) of each axis for several K^P (Fig 3.5), via
  :func:`oga_rs.identification.identify_axis` and :func:`oga_rs.linear.nichols`;

plus a metrics table. ``index.html`` embeds every PNG as a base64 data URI,
so the page can be mailed or archived alone. Needs matplotlib
(``pip install 'oga-rs[plot]'``).

Units: lengths mm, ε_C and tracking errors µm (rotary axes mdeg), feed m/min,
time s; velocity/acceleration/jerk in mm/s^n (rotary deg/s^n); currents A.
"""

from __future__ import annotations

import base64
import html
import io
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from .machine import ALL_AXES, Machine, frame_axes

__all__ = ["figure_names", "load_results", "write_report"]

_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"]


# ------------------------------------------------------------------ inputs
def _is_result_dir(p: Path) -> bool:
    return (p / "result.json").is_file()


def _load_folder(p: Path) -> dict[str, Any]:
    from .search import SearchResult

    if not p.exists():
        raise FileNotFoundError(f"result not found: {p}")
    if _is_result_dir(p):
        return {p.name: SearchResult.load(p)}
    if not p.is_dir():
        raise ValueError(f"{p} is neither a saved result folder (with result.json) nor a folder of results")
    subs = {d.name: d for d in sorted(p.iterdir()) if d.is_dir() and _is_result_dir(d)}
    if not subs:
        raise ValueError(f"{p} holds no saved result (no result.json in it or its sub-folders)")
    order: list[tuple[str, Path]] = []
    summary = p / "summary.parquet"
    if summary.is_file():
        try:
            for case in pl.read_parquet(summary, columns=["case"])["case"].to_list():
                folder = case.replace("(", "_").replace(")", "")
                if folder in subs:
                    order.append((case, subs.pop(folder)))
        except Exception:  # a foreign summary file: fall back to folder names
            pass
    rest = sorted(subs.items(), key=lambda kv: (kv[0] != "r0", kv[0]))
    return {name: SearchResult.load(d) for name, d in order + rest}


def load_results(results: Any) -> dict[str, Any]:
    """Normalise the inputs of :func:`write_report` to ``{case name: SearchResult}``.

    Parameters
    ----------
    results : SearchResult, mapping, path or list of paths
        A result, a mapping name → result (or result folder), a saved result
        folder, a folder of saved results (e.g. an ``oga demo`` output, ordered by
        its ``summary.parquet``), or a list of folders.

    Returns
    -------
    dict of str to SearchResult
        The results by case name, in order.
    """
    from .search import SearchResult

    if isinstance(results, SearchResult):
        label = results.method if results.gains in ("fixed",) else f"{results.method} {results.gains}"
        return {label: results}
    if isinstance(results, (str, Path)):
        return _load_folder(Path(results))
    if isinstance(results, Mapping):
        out = {}
        for k, v in results.items():
            if isinstance(v, SearchResult):
                out[str(k)] = v
            elif isinstance(v, (str, Path)):
                loaded = _load_folder(Path(v))
                if len(loaded) != 1:
                    raise ValueError(f"results[{k!r}] = {v} holds {len(loaded)} results; give one result folder")
                out[str(k)] = next(iter(loaded.values()))
            else:
                raise TypeError(f"results[{k!r}] must be a SearchResult or a result folder, got {type(v).__name__}")
        if not out:
            raise ValueError("no result to report")
        return out
    if isinstance(results, Iterable):
        out = {}
        for item in results:
            for k, v in load_results(item).items():
                name, i = k, 2
                while name in out:
                    name, i = f"{k} ({i})", i + 1
                out[name] = v
        if not out:
            raise ValueError("no result to report")
        return out
    raise TypeError(f"cannot report {type(results).__name__}; give SearchResult(s) or result folder(s)")


# ------------------------------------------------------------------ helpers
def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")
    return s or "case"


def _axes_of(res) -> list[str]:
    return [a for a in ALL_AXES if f"{a}_ref" in res.response.columns]


def _unit(machine: Machine, axis: str) -> tuple[str, str]:
    """(position unit, tracking-error unit)."""
    return ("deg", "mdeg") if machine.axis(axis)["kind"] == "rotary" else ("mm", "µm")


def _ref_joints(res) -> np.ndarray:
    r = res.response
    return np.column_stack(
        [r[f"{a}_ref"].to_numpy() if f"{a}_ref" in r.columns else r[a].to_numpy() for a in frame_axes(r.columns)]
    ).astype(np.float64)


def _act_joints(res) -> np.ndarray:
    return res.response.select(list(frame_axes(res.response.columns))).to_numpy().astype(np.float64)


def _te(res) -> float:
    t = res.response["t"].to_numpy()
    return float(np.median(np.diff(t))) if len(t) > 1 else 1.0


def _path_speed(machine: Machine, q: np.ndarray, te: float) -> np.ndarray:
    """Tool-centre (C_L) feed along the path, m/min, per sample."""
    cl = machine.fkt(q)[:, :3]
    v = np.linalg.norm(np.diff(cl, axis=0), axis=1) / te * 60.0 / 1000.0
    return np.concatenate([[0.0], v])


def _curvature(machine: Machine, q: np.ndarray) -> np.ndarray:
    """Curvature (1/mm) of the reference C_L path per sample; standstill
    samples take the value of the last moving sample."""
    from .geometry import polyline_curvature

    cl = machine.fkt(q)[:, :3]
    moved = np.concatenate([[True], np.linalg.norm(np.diff(cl, axis=0), axis=1) > 1e-9])
    idx = np.flatnonzero(moved)
    k = np.zeros(len(cl))
    if idx.size >= 3:
        kv = polyline_curvature(cl[idx])
        k = kv[np.maximum(np.searchsorted(idx, np.arange(len(cl)), side="right") - 1, 0)]
    return k


def _arc(res, machine: Machine) -> np.ndarray:
    if "s" in res.response.columns:
        return res.response["s"].to_numpy().astype(np.float64)
    cl = machine.fkt(_ref_joints(res))[:, :3]
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cl, axis=0), axis=1))])


def figure_names(names: Iterable[str]) -> list[str]:
    """The PNG file names :func:`write_report` writes for these case names.

    Parameters
    ----------
    names : iterable of str
        Case names, in report order.

    Returns
    -------
    list of str
        File names (``fig*.png``), in the order they are written.
    """
    names = list(names)
    out = ["fig3_7_path.png", "fig3_21_compare.png", "fig3_24b_hist.png", "fig3_5_nichols.png"]
    for n in names:
        s = _slug(n)
        out += [
            f"fig3_13_gains_{s}.png",
            f"fig3_15_kinematics_{s}.png",
            f"fig3_18_currents_{s}.png",
            f"fig3_24a_contour3d_{s}.png",
        ]
    return out


# ------------------------------------------------------------------ figures
def _fig_path(plt, cases, machine):
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    first = next(iter(cases.values()))
    s = _arc(first, machine)
    q = _ref_joints(first)
    ax[0].plot(s, _curvature(machine, q), color="k", lw=1)
    ax[0].set_ylabel("curvature κ (1/mm)")
    ax[0].set_title("Reference path: curvature, feedrate and contour error (Fig 3.7)")
    ax[1].plot(s, _path_speed(machine, q, _te(first)), color="k", lw=1.2, ls="--", label="setpoint")
    for (name, res), c in zip(cases.items(), _COLORS):
        s_i = _arc(res, machine)
        ax[1].plot(s_i, _path_speed(machine, _act_joints(res), _te(res)), color=c, lw=0.9, label=name)
        ax[2].plot(s_i, res.contour["eps_c"].to_numpy() * 1e3, color=c, lw=0.9, label=name)
    ax[1].set_ylabel("feed (m/min)")
    ax[1].legend(fontsize=8, loc="best")
    ax[2].set_ylabel("ε_C (µm)")
    ax[2].set_xlabel("arc length s along the reference path (mm)")
    ax[2].axhline(0, color="grey", lw=0.5)
    ax[2].legend(fontsize=8, loc="best")
    return fig


def _fig_gains(plt, name, res):
    sched = res.schedule
    axes = [c[3:] for c in sched.columns if c.startswith("kp_")]
    kinds = [("kp", "K^P (m/min/mm)"), ("kf", "K^F")]
    if (
        any(
            f"kg_{a}" in sched.columns
            and np.ptp(sched[f"kg_{a}"].to_numpy()) > 0
            or (f"kg_{a}" in sched.columns and float(sched[f"kg_{a}"][0]) != 1.0)
            for a in axes
        )
        or res.gains == "global"
    ):
        kinds.append(("kg", "K^global"))
    fig, ax = plt.subplots(len(kinds), 1, figsize=(10, 2.6 * len(kinds) + 0.6), sharex=True, squeeze=False)
    t = sched["t"].to_numpy()
    starts = [int(i) for i in (res.counts or {}).get("horizon_starts", []) if 0 <= int(i) < len(t)]
    for row, (k, label) in enumerate(kinds):
        a_ = ax[row][0]
        for a, c in zip(axes, _COLORS):
            col = f"{k}_{a}"
            if col in sched.columns:
                a_.step(t, sched[col].to_numpy(), where="post", color=c, lw=1.1, label=a)
        for j, i in enumerate(starts):
            a_.axvline(t[i], color="grey", lw=0.7, ls=":", label="horizon start" if (j == 0 and row == 0) else None)
        a_.set_ylabel(label)
        a_.legend(fontsize=8, loc="best", ncol=4)
    ax[0][0].set_title(f"{name}: gain schedules ({res.method}, {res.gains}) (Figs 3.13, 3.14)")
    ax[-1][0].set_xlabel("t (s)")
    return fig


def _fig_kinematics(plt, name, res, machine):
    r = res.response
    axes = _axes_of(res)
    t = r["t"].to_numpy()
    fig, ax = plt.subplots(len(axes), 3, figsize=(13, 2.6 * len(axes) + 0.6), sharex=True, squeeze=False)
    for i, a in enumerate(axes):
        lims = machine.limits_internal(a)
        u, _ = _unit(machine, a)
        for j, (col, lab, lim) in enumerate(zip(("vel", "acc", "jerk"), ("V", "A", "J"), lims)):
            x = r[f"{a}_{col}"].to_numpy()
            ax[i][j].plot(t, x, color=_COLORS[j], lw=0.9)
            for sgn in (1, -1):
                ax[i][j].axhline(sgn * lim, color="r", ls="--", lw=0.8)
            ax[i][j].set_ylabel(f"{a} {lab} ({u}/s{'' if j == 0 else '^' + str(j + 1)})")
            peak = float(np.max(np.abs(x))) if x.size else 0.0
            ax[i][j].set_title(f"max |{lab}| = {peak:.3g} ({peak / lim:.0%} of limit)", fontsize=8)
    for j in range(3):
        ax[-1][j].set_xlabel("t (s)")
    fig.suptitle(f"{name}: axis velocity, acceleration, jerk against limits (Figs 3.15, 3.16)")
    fig.tight_layout()
    return fig


def _fig_currents(plt, name, res, machine):
    r = res.response
    axes = _axes_of(res)
    t = r["t"].to_numpy()
    fig, ax = plt.subplots(len(axes), 2, figsize=(12, 2.6 * len(axes) + 0.6), sharex=True, squeeze=False)
    for i, a in enumerate(axes):
        imax = r[f"{a}_i_max"].to_numpy()
        util = r[f"{a}_i_util"].to_numpy()
        with np.errstate(divide="ignore", invalid="ignore"):
            ilim = np.where(util > 1e-12, np.abs(imax) / util, np.nan)
        ax[i][0].plot(t, np.abs(imax), color=_COLORS[0], lw=0.9, label="max |I| per sample")
        ax[i][0].plot(t, ilim, color="r", ls="--", lw=0.8, label="f(V_m)/K_t (2.36)")
        ax[i][0].set_ylabel(f"{a} current (A)")
        ax[i][0].legend(fontsize=7, loc="best")
        di = r[f"{a}_di_max"].to_numpy()
        dlim = machine.current_increment_limit(a)
        ax[i][1].plot(t, np.abs(di), color=_COLORS[1], lw=0.9, label="max |ΔI| per sample")
        ax[i][1].axhline(dlim, color="r", ls="--", lw=0.8, label="k_I·I^n (2.38)")
        ax[i][1].set_ylabel(f"{a} ΔI (A)")
        ax[i][1].legend(fontsize=7, loc="best")
    ax[-1][0].set_xlabel("t (s)")
    ax[-1][1].set_xlabel("t (s)")
    fig.suptitle(f"{name}: motor current and current increment against limits (Fig 3.18)")
    fig.tight_layout()
    return fig


def _fig_compare(plt, cases, machine):
    axes = sorted({a for res in cases.values() for a in _axes_of(res)}, key=ALL_AXES.index)
    n = 2 + len(axes)
    fig, ax = plt.subplots(n, 1, figsize=(10, 2.2 * n + 0.6), sharex=True)
    for (name, res), c in zip(cases.items(), _COLORS):
        r = res.response
        t = r["t"].to_numpy()
        ax[0].plot(t, _path_speed(machine, _act_joints(res), _te(res)), color=c, lw=0.9, label=name)
        for i, a in enumerate(axes):
            if f"{a}_err" in r.columns:
                ax[1 + i].plot(t, r[f"{a}_err"].to_numpy() * 1e3, color=c, lw=0.9, label=name)
        ax[-1].plot(t, res.contour["eps_c"].to_numpy() * 1e3, color=c, lw=0.9, label=name)
    ax[0].set_ylabel("feed (m/min)")
    ax[0].set_title("Feedrate, tracking and contour errors of the cases (Figs 3.21, 3.22)")
    ax[0].legend(fontsize=8, loc="best")
    for i, a in enumerate(axes):
        ax[1 + i].set_ylabel(f"e_{a} ({_unit(machine, a)[1]})")
    ax[-1].set_ylabel("ε_C (µm)")
    ax[-1].set_xlabel("t (s)")
    return fig


def _fig_hist(plt, cases):
    fig, ax = plt.subplots(figsize=(9, 4.5))
    all_e = np.concatenate([res.contour["eps_c"].to_numpy() * 1e3 for res in cases.values()])
    all_e = all_e[np.isfinite(all_e)]
    lo, hi = (float(all_e.min()), float(all_e.max())) if all_e.size else (-1.0, 1.0)
    if hi <= lo:
        lo, hi = lo - 1.0, hi + 1.0
    bins = np.linspace(lo, hi, 51)
    for (name, res), c in zip(cases.items(), _COLORS):
        e = res.contour["eps_c"].to_numpy() * 1e3
        ax.hist(
            e[np.isfinite(e)],
            bins=bins,
            histtype="step",
            lw=1.4,
            color=c,
            label=f"{name} (mean |ε_C| {res.mean_abs_um:.2f} µm)",
        )
    ax.set_xlabel("ε_C (µm)")
    ax.set_ylabel("samples")
    ax.set_title("Histogram of the contour error (Fig 3.24b)")
    ax.legend(fontsize=8)
    return fig


def _fig_contour3d(plt, name, res):
    ce = res.contour
    x, y, z = (ce[c].to_numpy() for c in ("cc_x", "cc_y", "cc_z"))
    e = ce["eps_c"].to_numpy() * 1e3
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    # colour scale: the 99th percentile of |ε_C| (isolated spikes would wash out the rest)
    lim = float(np.nanpercentile(np.abs(e), 99)) if e.size and np.isfinite(e).any() else 1.0
    lim = lim if lim > 0 else 1.0
    sc = ax.scatter(x, y, z, c=e, cmap="turbo", vmin=-lim, vmax=lim, s=9, depthshade=False)
    # equal scales: a path in a plane must not be stretched along the flat direction
    finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if finite.any():
        span = max(float(np.ptp(v[finite])) for v in (x, y, z)) or 1.0
        for setter, v in ((ax.set_xlim, x), (ax.set_ylim, y), (ax.set_zlim, z)):
            c = 0.5 * (float(v[finite].min()) + float(v[finite].max()))
            setter(c - 0.55 * span, c + 0.55 * span)
    fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.12, extend="both", label="ε_C (µm), > 0 undercut; scale ±p99 |ε_C|")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"{name}: contour error along the C_C path (Fig 3.24a)")
    return fig


def _fig_nichols(plt, cases, machine):
    from . import linear
    from .identification import identify_axis

    axes = sorted({a for res in cases.values() for a in _axes_of(res)}, key=ALL_AXES.index) or ["Y"]
    fig, ax = plt.subplots(1, len(axes), figsize=(5.2 * len(axes), 4.8), squeeze=False)
    for i, a in enumerate(axes):
        a_ = ax[0][i]
        try:
            mdl = identify_axis(machine, a)
        except Exception as exc:  # identification is best effort in a report
            a_.text(
                0.5,
                0.5,
                f"identification of {a} failed:\n{exc}",
                ha="center",
                va="center",
                transform=a_.transAxes,
                fontsize=8,
            )
            continue
        kmax = float(mdl.kp_max.k_max)
        lo, hi = machine.kp_range(a)
        gains = sorted({round(g, 3) for g in (lo, 0.5 * (lo + kmax), kmax, 1.5 * kmax) if g > 0})
        w = linear.frequencies(mdl.te, 800, 4.0)
        for g, c in zip(gains, _COLORS):
            ph, db = linear.nichols(np.asarray(mdl.position_num) * g * linear.KP_SCALE, mdl.position_den, mdl.te, w)
            label = f"K^P = {g:g}" + (" (K^P,max)" if abs(g - kmax) < 1e-9 else "")
            a_.plot(ph, db, color=c, lw=1.1, label=label)
        a_.plot([-180], [0], "k+", ms=10)
        a_.axhline(0, color="grey", lw=0.5)
        a_.axvline(-180, color="grey", lw=0.5)
        a_.set_xlabel("open-loop phase (deg)")
        a_.set_ylabel("open-loop gain (dB)")
        a_.set_ylim(-60, 40)
        a_.set_title(f"axis {a}: position open loop, K^P,max = {kmax:g}", fontsize=9)
        a_.legend(fontsize=7, loc="best")
    fig.suptitle("Black–Nichols plot of the identified position loop (Fig 3.5)")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ metrics / HTML
def _metrics_rows(cases) -> list[dict[str, Any]]:
    ref = cases.get("r0")
    rows = []
    for name, res in cases.items():
        util = res.utilisation
        m = res.metrics
        rows.append(
            {
                "case": name,
                "method": res.method,
                "gains": res.gains,
                "mean |ε_C| µm": res.mean_abs_um,
                "RMS ε_C µm": float(m.get("rms_um", np.nan)),
                "max |ε_C| µm": float(m.get("max_abs_um", np.nan)),
                "p95 |ε_C| µm": float(m.get("p95_um", np.nan)),
                "vs r0": None if ref is None or res is ref else res.mean_abs_um / ref.mean_abs_um - 1.0,
                "worst V/A/J util": max(float(util[c].max()) for c in ("v_util", "a_util", "j_util")),
                "worst I/ΔI util": max(float(util[c].max()) for c in ("i_util", "di_util")),
                "time s": float(res.wall_time_s),
            }
        )
    return rows


def _fmt(v: Any, key: str) -> str:
    if v is None:
        return "-"
    if key == "vs r0":
        return f"{v * 100:+.1f} %"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 1e4 else f"{v:.3g}"
    return html.escape(str(v))


def _html(
    title: str, rows: list[dict], sections: list[tuple[str, list[tuple[str, str, bytes]]]], notes: list[str]
) -> str:
    keys = list(rows[0].keys()) if rows else []
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r[k], k)}</td>" for k in keys) + "</tr>" for r in rows)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em;color:#222}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}"
        "th{background:#eee}td:first-child{text-align:left}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}"
        "figcaption{font-size:0.9em;color:#555}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<h2>Metrics</h2>",
        "<p>Contour error ε_C of (3.4) in µm; utilisation 1.0 = at the limit of (2.29)-(2.38).</p>",
        f'<table id="metrics"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>',
    ]
    for note in notes:
        parts.append(f"<p><em>{html.escape(note)}</em></p>")
    for heading, figs in sections:
        parts.append(f"<h2>{html.escape(heading)}</h2>")
        for fname, caption, png in figs:
            b64 = base64.b64encode(png).decode("ascii")
            parts.append(
                f'<figure><img src="data:image/png;base64,{b64}" alt="{html.escape(fname)}" data-file="{html.escape(fname)}">'
                f"<figcaption>{html.escape(caption)} ({html.escape(fname)})</figcaption></figure>"
            )
    parts.append("</body></html>")
    return "\n".join(parts)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def write_report(
    results: Any,
    out_dir: str | Path,
    machine: Machine | None = None,
    *,
    overwrite: bool = False,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Write the PNG figures and ``index.html`` of ``results`` into ``out_dir``.

    Existing files of the report are replaced only with ``overwrite=True``
    (``FileExistsError`` otherwise, before anything is written); other files in
    ``out_dir`` are never touched. Needs matplotlib (``ImportError`` naming the
    extra otherwise).

    Parameters
    ----------
    results : SearchResult, mapping, path or list of paths
        As for :func:`load_results`.
    out_dir : path
        The report folder.
    machine : Machine, optional
        Limits, kinematics and the identified loops (default: the machine
        recorded in the first result, else the bundled Mikron UCP 710).
    overwrite : bool
        Replace an existing report.
    title : str, optional
        Page title.
    dpi : int
        Figure resolution, dots per inch.

    Returns
    -------
    pathlib.Path
        The path of ``index.html``. Figures show contour errors in µm, positions
        in mm (deg), gains in their units (K^P m/min/mm).
    """
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("reports need matplotlib: pip install 'oga-rs[plot]'") from None

    cases = load_results(results)
    if machine is None:
        recorded = next((r.config.get("machine_toml") for r in cases.values() if r.config.get("machine_toml")), None)
        machine = Machine.from_toml_text(recorded) if recorded else Machine.mikron_ucp710()
    out = Path(out_dir)
    targets = ["index.html", *figure_names(cases)]
    if len({_slug(n) for n in cases}) != len(cases):
        raise ValueError(f"case names {list(cases)} collide once made file names; rename them")
    if not overwrite:
        for f in targets:
            if (out / f).exists():
                raise FileExistsError(f"{out / f} exists; pass overwrite=True (--overwrite) to replace the report")
    out.mkdir(parents=True, exist_ok=True)

    def render(fig) -> bytes:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        return buf.getvalue()

    sections: list[tuple[str, list[tuple[str, str, bytes]]]] = []
    notes: list[str] = []
    with plt.rc_context({"axes.grid": True, "grid.alpha": 0.3, "font.size": 9}):
        sections.append(
            (
                "Along the path",
                [
                    (
                        "fig3_7_path.png",
                        "Curvature, feedrate and contour error along the reference path (Fig 3.7)",
                        render(_fig_path(plt, cases, machine)),
                    ),
                ],
            )
        )
        sections.append(
            (
                "Comparison of the cases",
                [
                    (
                        "fig3_21_compare.png",
                        "Feedrate, axis tracking errors and contour error (Figs 3.21, 3.22)",
                        render(_fig_compare(plt, cases, machine)),
                    ),
                    ("fig3_24b_hist.png", "Histogram of ε_C (Fig 3.24b)", render(_fig_hist(plt, cases))),
                ],
            )
        )
        for name, res in cases.items():
            s = _slug(name)
            figs = [
                (
                    f"fig3_13_gains_{s}.png",
                    f"{name}: gain schedules; dotted lines are OGA(a) horizon starts (Figs 3.13, 3.14)",
                    render(_fig_gains(plt, name, res)),
                ),
                (
                    f"fig3_15_kinematics_{s}.png",
                    f"{name}: velocity, acceleration and jerk against ±limits (Figs 3.15, 3.16)",
                    render(_fig_kinematics(plt, name, res, machine)),
                ),
                (
                    f"fig3_18_currents_{s}.png",
                    f"{name}: motor current and ΔI against limits (Fig 3.18)",
                    render(_fig_currents(plt, name, res, machine)),
                ),
                (
                    f"fig3_24a_contour3d_{s}.png",
                    f"{name}: ε_C along the C_C path (Fig 3.24a)",
                    render(_fig_contour3d(plt, name, res)),
                ),
            ]
            sections.append((f"Case {name}", figs))
        sections.append(
            (
                "Identified position loop",
                [
                    (
                        "fig3_5_nichols.png",
                        "Black–Nichols plot of K^P·G(z) for several K^P (Fig 3.5)",
                        render(_fig_nichols(plt, cases, machine)),
                    ),
                ],
            )
        )
    notes.append(
        f"Machine: {machine.name} (Te = {machine.te * 1e3:g} ms). Figures use this machine's limits and kinematics."
    )
    for _, figs in sections:
        for fname, _, png in figs:
            _atomic_write(out / fname, png)
    page = _html(title or f"oga-rs report: {', '.join(cases)}", _metrics_rows(cases), sections, notes)
    index = out / "index.html"
    _atomic_write(index, page.encode("utf-8"))
    return index
