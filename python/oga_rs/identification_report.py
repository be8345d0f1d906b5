"""Outputs of ``oga identify``: the identified machine file and an HTML page of the fits.

The machine file is the base file's text with the identified values replaced
and a comment on each saying it was identified, from which file and with
which fit error (:func:`oga_rs.machine_text.replace_values`); everything else,
comments included, is the base file's. The page shows measured against model
for every experiment (step records: velocity and current; sweep: steady
currents and the fitted law (A.9); position-loop trace: tracking errors, the
validation of Fig 2.3) with a table of the identified values. Neither output
replaces an existing file unless asked (``force=True``, ``--force``).
"""

from __future__ import annotations

import base64
import html
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import __version__
from .drive_fit import friction_current

if TYPE_CHECKING:
    from .identification import AxisFit

__all__ = ["fit_summary", "write_fit_report", "write_machine_file"]


def _check_target(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; pass force=True (--force) to replace it")


def _write(path: Path, data: bytes, force: bool) -> None:
    _check_target(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    if force:
        tmp.replace(path)
        return
    try:
        os.link(tmp, path)  # fails if the file appeared meanwhile: never replaced without force
    except FileExistsError:
        tmp.unlink()
        raise FileExistsError(f"{path} exists; pass force=True (--force) to replace it") from None
    tmp.unlink()


def write_machine_file(fit: AxisFit, path: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write the identified machine TOML.

    Parameters
    ----------
    fit : AxisFit
        The result of :func:`oga_rs.identification.fit_axis`.
    path : path
        The output file.
    force : bool
        Replace an existing file (``FileExistsError`` otherwise, nothing written).

    Returns
    -------
    pathlib.Path
        The file written; it loads with :meth:`oga_rs.Machine.from_toml` to
        ``fit.machine`` (values in the machine file's units).
    """
    p = Path(path)
    files = ", ".join(f"{k}: {', '.join(v)}" for k, v in fit.sources.items())
    head = (
        f"# Axis {fit.axis} identified by `oga identify` (oga-rs {__version__}) from measured traces ({files}).\n"
        f"# Base machine: {fit.base.source}. Values marked 'identified' were fitted; every other value is the base file's.\n"
        f"# K^P,max (2.39) of the identified axis: {fit.kp_max.k_max:.1f} (exact {fit.kp_max.k_exact:.3f}).\n"
    )
    _write(p, (head + fit.text).encode("utf-8"), force)
    return p


def fit_summary(fit: AxisFit) -> dict:
    """The numbers of a fit as plain values (for ``--json`` and reports).

    Parameters
    ----------
    fit : AxisFit
        The result of :func:`oga_rs.identification.fit_axis`.

    Returns
    -------
    dict
        ``axis``; ``values`` (dotted path -> identified value, machine-file
        units); ``base_values`` (the same paths in the base machine);
        ``step_velocity_rms`` and ``step_current_rms`` per step record (fractions
        of the amplitude / peak current); ``friction_rms_A``;
        ``validation_rms_diff`` and ``validation_rms_measured`` (µm or mdeg);
        ``kp_max``, ``kp_exact`` (m/min/mm or rad/min/mrad), ``kp_range``,
        ``kf_range``.
    """
    base = {}
    for path in fit.values:
        node = fit.base.data
        for part in path.split("."):
            node = node[part]
        base[path] = node
    v = fit.validation
    return {
        "axis": fit.axis,
        "values": dict(fit.values),
        "base_values": base,
        "sources": fit.sources,
        "step_velocity_rms": list(fit.loop.velocity_rms),
        "step_current_rms": list(fit.loop.current_rms),
        "friction_rms_A": None if fit.friction is None else fit.friction.rms,
        "validation_rms_diff": None if v is None else v.rms_diff,
        "validation_rms_measured": None if v is None else v.rms_measured,
        "validation_rms_diff_base": None if v is None else v.rms_diff_base,
        "kp_max": fit.kp_max.k_max,
        "kp_exact": fit.kp_max.k_exact,
        "kp_range": list(fit.kp_range),
        "kf_range": list(fit.kf_range),
        "kf_identified": fit.kf_identified,
    }


def _fig_steps(plt, fit: AxisFit):
    n = len(fit.steps)
    with_current = any(t.has("current") for t in fit.steps)
    rows = 2 if with_current else 1
    fig, axs = plt.subplots(rows, n, figsize=(3.2 * n, 2.6 * rows), squeeze=False)
    rotary = fit.base.axis(fit.axis)["kind"] == "rotary"
    vu = "rpm" if rotary else "m/min"
    for j, (tr, mod) in enumerate(zip(fit.steps, fit.loop.model)):
        t_ms = (tr.t - tr.t[0]) * 1e3
        ax = axs[0][j]
        ax.plot(t_ms, tr.columns["command"], color="#999", lw=0.8, label="command")
        ax.plot(t_ms, tr.columns["velocity"], ".", ms=2, color="#1f77b4", label="measured")
        ax.plot(t_ms, mod["velocity"], color="#d62728", lw=1.0, label="model")
        ax.set_title(f"{tr.name}\nRMS {100 * fit.loop.velocity_rms[j]:.2f} % of the step", fontsize=8)
        ax.set_ylabel(f"velocity, {vu}")
        if j == 0:
            ax.legend(fontsize=7)
        if with_current:
            ax = axs[1][j]
            current_rms = fit.loop.current_rms[j]  # None exactly for a record without current
            if tr.has("current") and current_rms is not None:
                ax.plot(t_ms, tr.columns["current"], ".", ms=2, color="#1f77b4", label="measured")
                ax.plot(t_ms, mod["current"], color="#d62728", lw=1.0, label="model")
                ax.set_title(f"current RMS {100 * current_rms:.2f} % of the peak", fontsize=8)
            ax.set_ylabel("current, A")
            ax.set_xlabel("t, ms")
        else:
            ax.set_xlabel("t, ms")
    fig.tight_layout()
    return fig


def _fig_delay(plt, fit: AxisFit):
    fig, ax = plt.subplots(figsize=(5, 2.6))
    tv = fit.base.data["machine"]["velocity_loop_period"]
    d = sorted(fit.loop.cost_by_delay)
    ax.semilogy([k * tv * 1e3 for k in d], [fit.loop.cost_by_delay[k] for k in d], "o-", ms=3)
    ax.axvline(fit.loop.feedback_delay * 1e3, color="#d62728", lw=0.8)
    ax.set_xlabel("speed-feedback dead time, ms")
    ax.set_ylabel("least-squares cost")
    fig.tight_layout()
    return fig


def _fig_friction(plt, fit: AxisFit):
    f = fit.friction
    assert f is not None
    rotary = fit.base.axis(fit.axis)["kind"] == "rotary"
    vu = "rev/min" if rotary else "m/min"
    fig, ax = plt.subplots(figsize=(6, 3.2))
    vmax = float(np.max(np.abs(f.velocity)))
    vv = np.concatenate([np.linspace(-vmax, -vmax * 1e-3, 200), np.linspace(vmax * 1e-3, vmax, 200)])
    b = fit.base.axis(fit.axis)["friction"]
    ig0 = fit.base.axis(fit.axis)["mechanics"]["gravity_current"]
    ax.plot(
        vv, friction_current([b["a"], b["b"], b["c"], b["d"], ig0], vv), "--", color="#999", lw=1, label="base file"
    )
    ax.plot(
        vv, friction_current([f.a, f.b, f.c, f.d, f.gravity_current], vv), color="#d62728", lw=1.2, label="fitted (A.9)"
    )
    ax.plot(f.velocity, f.current, "o", ms=4, color="#1f77b4", label="measured steady current")
    ax.set_xlabel(f"velocity, {vu}")
    ax.set_ylabel("current, A")
    ax.set_title(f"{fit.sweep.name if fit.sweep else ''}: fit RMS {f.rms:.3g} A", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _fig_validation(plt, fit: AxisFit):
    v = fit.validation
    assert v is not None
    rotary = fit.base.axis(fit.axis)["kind"] == "rotary"
    eu = "mdeg" if rotary else "µm"
    fig, (ax, dx) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    t = v.trace.t - v.trace.t[0]
    ax.plot(t, v.measured_error * 1e3, color="#1f77b4", lw=1.0, label="measured")
    ax.plot(t, v.model_error * 1e3, color="#d62728", lw=0.9, label="identified model")
    ax.plot(t, v.base_error * 1e3, "--", color="#999", lw=0.8, label="base model")
    ax.set_ylabel(f"tracking error, {eu}")
    ax.set_title(f"{v.trace.name}: K^P = {v.kp:g}, K^F = {v.kf:g} (validation as Fig 2.3)", fontsize=9)
    ax.legend(fontsize=7)
    dx.plot(
        t,
        (v.model_error - v.measured_error) * 1e3,
        color="#d62728",
        lw=0.8,
        label=f"identified (RMS {v.rms_diff:.3g} {eu})",
    )
    dx.plot(
        t,
        (v.base_error - v.measured_error) * 1e3,
        "--",
        color="#999",
        lw=0.8,
        label=f"base (RMS {v.rms_diff_base:.3g} {eu})",
    )
    dx.set_xlabel("t, s")
    dx.set_ylabel(f"model − measured, {eu}")
    dx.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write_fit_report(fit: AxisFit, path: str | os.PathLike[str], *, force: bool = False, dpi: int = 100) -> Path:
    """Write a self-contained HTML page of the fits (figures embedded as PNG data URIs).

    Parameters
    ----------
    fit : AxisFit
        The result of :func:`oga_rs.identification.fit_axis`.
    path : path
        The ``.html`` file.
    force : bool
        Replace an existing file (``FileExistsError`` otherwise, nothing written).
    dpi : int
        Figure resolution, dots per inch.

    Returns
    -------
    pathlib.Path
        The page. Velocities in m/min (rotary rpm), currents A, tracking errors
        µm (rotary mdeg), K^P m/min/mm (rotary rad/min/mrad).
    """
    p = Path(path)
    _check_target(p, force)
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("the identification page needs matplotlib: pip install 'oga-rs[plot]'") from None

    def render(fig) -> str:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        return base64.b64encode(buf.getvalue()).decode("ascii")

    figs: list[tuple[str, str]] = []
    with plt.rc_context({"axes.grid": True, "grid.alpha": 0.3, "font.size": 8}):
        figs.append(("Velocity-loop steps: measured against the identified model", render(_fig_steps(plt, fit))))
        figs.append(("Step-fit cost against the speed-feedback dead time", render(_fig_delay(plt, fit))))
        if fit.friction is not None:
            figs.append(
                ("Constant-velocity sweep: steady current and the friction law (A.9)", render(_fig_friction(plt, fit)))
            )
        if fit.validation is not None:
            figs.append(("Position-loop validation: tracking error (Fig 2.3)", render(_fig_validation(plt, fit))))
    s = fit_summary(fit)

    def cell(x) -> str:
        if isinstance(x, list):
            return "[" + ", ".join(f"{float(v):.6g}" for v in x) + "]"
        if isinstance(x, float):
            return f"{x:.6g}"
        return html.escape(str(x))

    rows = "".join(
        f"<tr><td><code>{html.escape(k)}</code></td><td>{cell(s['base_values'][k])}</td><td>{cell(v)}</td>"
        f"<td class=l>{html.escape(fit.notes.get(k, ''))}</td></tr>"
        for k, v in fit.values.items()
    )
    unit = "rad/min/mrad" if fit.base.axis(fit.axis)["kind"] == "rotary" else "m/min/mm"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>oga identify: axis {html.escape(fit.axis)}</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em;color:#222}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}"
        "th{background:#eee}td:first-child,td.l{text-align:left}figure{margin:1em 0}img{max-width:100%}"
        "figcaption{font-size:0.9em;color:#555}</style></head><body>",
        f"<h1>Axis {html.escape(fit.axis)} identified from measured traces</h1>",
        f"<p>Base machine: {html.escape(str(fit.base.source))}. Traces: "
        + html.escape("; ".join(f"{k}: {', '.join(v)}" for k, v in fit.sources.items()))
        + "</p>",
        f"<p>K<sup>P,max</sup> (2.39) of the identified loop: <b>{fit.kp_max.k_max:.1f} {unit}</b> "
        f"(exact {fit.kp_max.k_exact:.3f}, {html.escape(fit.kp_max.binding)} binding; GM ≥ 15 dB, PM ≥ 70° of (2.28)). "
        f"Admissible K<sup>P</sup> [{fit.kp_range[0]:g}, {fit.kp_range[1]:g}], K<sup>F</sup> "
        f"[{fit.kf_range[0]:g}, {fit.kf_range[1]:g}]"
        + ("" if fit.kf_identified else " (K<sup>F</sup> range from the base file: no position-loop trace)")
        + ".</p>",
        '<table id="values"><thead><tr><th>value</th><th>base</th><th>identified</th><th>note</th></tr></thead>'
        f"<tbody>{rows}</tbody></table>",
    ]
    if fit.validation is not None:
        v = fit.validation
        eu = "mdeg" if unit.startswith("rad") else "µm"
        parts.append(
            f"<p>Validation: RMS of model − measured tracking error {v.rms_diff:.4g} {eu} "
            f"({100 * v.rms_diff / max(v.rms_measured, 1e-300):.2f} % of the measured RMS {v.rms_measured:.4g} {eu}); "
            f"base model {v.rms_diff_base:.4g} {eu}.</p>"
        )
    for caption, b64 in figs:
        parts.append(
            f'<figure><img src="data:image/png;base64,{b64}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    parts.append("</body></html>")
    _write(p, "\n".join(parts).encode("utf-8"), force)
    return p
