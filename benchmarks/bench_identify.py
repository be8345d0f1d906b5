"""Recovery of a known drive by `oga_rs.identification.fit_axis` from noisy simulated traces.

The "measured" traces are simulated from the bundled Mikron machine
(`oga_rs.synthetic_traces.measured_traces`: four velocity steps of ±2 and ±5
m/min (rotary ±1 and ±2.5 rpm) at 0.25 ms, a constant-velocity sweep of 20
speeds at 1 ms, a position-loop trace of the bundled demo setpoints at 6 ms;
encoder quantisation, velocity noise σ = p·step, current noise σ = p·peak)
at noise levels p = 0, 1 %, 3 % (seeds 0-4; p = 0 is deterministic), and the
fit starts from a wrong base machine (every identified value off by 15-70 %,
dead time 0). K^F,max (2.43) on the thesis-like part planned at 3 m/min, against the file's machine on the same setpoints (this package's K^F,max there is not Table 3.1's, see bench_kfmax.py). Relative errors of the identified values against the file's;
K^P,max (2.39) of the identified loops against Table 3.1 (3.4, 2.7, 2.7 for
Y, Z, A) on the conditions of (3.3); fit RMS of each experiment.

Run: .venv/bin/python benchmarks/bench_identify.py   (after `make build`)
Writes benchmarks/results/identify.md and prints it.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

import oga_rs
from oga_rs.constraints import kf_max
from oga_rs.drive_fit import friction_current
from oga_rs.identification import fit_axis
from oga_rs.synthetic_traces import measured_traces

OUT = Path(__file__).resolve().parent / "results" / "identify.md"
NOISE = (0.0, 0.01, 0.03)
SEEDS = (0, 1, 2, 3, 4)
TABLE_3_1 = {"Y": 3.4, "Z": 2.7, "A": 2.7}
PARAMS = (
    ("velocity_pi.kp", 0.65),
    ("velocity_pi.ti", 1.7),
    ("current_pi.kp", 1.5),
    ("friction.a", 1.15),
    ("friction.b", 0.85),
    ("friction.c", 1.4),
    ("friction.d", 0.7),
)


def wrong_base(machine: oga_rs.Machine, axis: str) -> oga_rs.Machine:
    a = machine.axis(axis)
    vals = {}
    for path, factor in PARAMS:
        table, key = path.split(".")
        vals[f"axes.{axis}.{path}"] = a[table][key] * factor
    vals[f"axes.{axis}.velocity_pi.feedback_delay"] = 0.0
    vals[f"axes.{axis}.friction.i0"] = vals[f"axes.{axis}.friction.a"] + vals[f"axes.{axis}.friction.c"]
    return machine.with_values(vals)


ROOT = Path(__file__).resolve().parent.parent
_PLANNED: dict = {}


def thesis_like_setpoints(truth):
    """The thesis-like part planned at 3 m/min: the trajectory of Table 3.1's K^F,max."""
    if "sp" not in _PLANNED:
        _PLANNED["sp"] = oga_rs.plan(truth, oga_rs.read_toolpath(ROOT / "fixtures/parts/thesis_like_yza.cl"), feed=3.0)
    return _PLANNED["sp"]


def run(truth, axis, noise, seed):
    tr = measured_traces(truth, axis, noise=noise, seed=seed)
    sp = thesis_like_setpoints(truth)
    t0 = time.perf_counter()
    fit = fit_axis(
        tr["steps"],
        tr["sweep"],
        tr["validation"],
        machine=wrong_base(truth, axis),
        axis=axis,
        kp=tr["kp"],
        kf=tr["kf"],
        kf_setpoints=sp,
    )
    return fit, time.perf_counter() - t0


def errors(truth, axis, fit):
    a = truth.axis(axis)
    out = {}
    for path, _ in PARAMS:
        table, key = path.split(".")
        true = a[table][key]
        out[path] = (fit.values[f"axes.{axis}.{path}"] - true) / abs(true)
    out["velocity_pi.feedback_delay"] = (
        fit.values[f"axes.{axis}.velocity_pi.feedback_delay"] - a["velocity_pi"]["feedback_delay"]
    ) / a["velocity_pi"]["feedback_delay"]
    out["friction.i0"] = (fit.values[f"axes.{axis}.friction.i0"] - a["friction"]["i0"]) / a["friction"]["i0"]
    # The law itself: largest error of the friction current over the swept speeds, relative to the true current.
    v = np.geomspace(0.01, 0.83, 200) * a["limits"]["v_max"]
    f = fit.friction
    true = friction_current([a["friction"][k] for k in "abcd"], v)
    out["friction law i(V)"] = float(np.max(np.abs(friction_current([f.a, f.b, f.c, f.d], v) - true) / np.abs(true)))
    return out


def main() -> None:
    truth = oga_rs.Machine.mikron_ucp710()
    lines = [
        "# Identification of a known drive from noisy simulated traces (`benchmarks/bench_identify.py`)",
        "",
        __doc__.split("\n\n")[1].replace("\n", " "),
        "",
    ]
    # ---------------------------------------------------------------- Y, every noise level
    results = {p: [run(truth, "Y", p, s) for s in (SEEDS if p > 0 else (0,))] for p in NOISE}
    errs = {p: [errors(truth, "Y", f) for f, _ in rs] for p, rs in results.items()}
    keys = list(errs[0.0][0])
    lines += [
        "## Y axis: relative error of the identified values",
        "",
        "Mean |error| over the seeds, largest in brackets; 0 % is one deterministic run.",
        "",
        "| value | file | " + " | ".join(f"{100 * p:g} % noise" for p in NOISE) + " |",
        "|---|---|" + "---|" * len(NOISE),
    ]
    for k in keys:
        table, _, key = k.partition(".")
        cells = []
        for p in NOISE:
            e = [abs(x[k]) for x in errs[p]]
            cells.append(
                f"{100 * e[0]:.2g} %" if p == 0 else f"{100 * statistics.mean(e):.2g} % ({100 * max(e):.2g} %)"
            )
        ref = f"{truth.axis('Y')[table][key]:.6g}" if key else "(A.9) at 0.01-0.83 V^max"
        lines.append(f"| `{k}` | {ref} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Linearised standard errors the fit reports (mean over the seeds), relative:",
        "",
        "| noise | velocity kp | velocity ti | current kp | friction a | b | c | d |",
        "|---|---|---|---|---|---|---|---|",
    ]
    fa = truth.axis("Y")["friction"]
    for p in NOISE[1:]:
        ls = np.mean([f.loop.relative_std for f, _ in results[p]], axis=0)
        fs = np.mean([np.array(f.friction.std[:4]) / np.abs([fa[c] for c in "abcd"]) for f, _ in results[p]], axis=0)
        lines.append(f"| {100 * p:g} % | " + " | ".join(f"{100 * x:.2g} %" for x in [*ls, *fs]) + " |")
    lines += [
        "",
        "## Y axis: K^P,max (2.39) and fit RMS of each experiment",
        "",
        "| noise | seed | K^P,max | exact | K^F range | worst step velocity RMS (% of step) | worst step current RMS (% of peak) "
        "| sweep RMS (A) | validation RMS diff (µm) | measured RMS (µm) | base model RMS diff (µm) | fit time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p, rs in results.items():
        for seed, (f, dt) in zip(SEEDS, rs):
            v = f.validation
            lines.append(
                f"| {100 * p:g} % | {seed} | {f.kp_max.k_max:.1f} | {f.kp_max.k_exact:.3f} | "
                f"[{f.kf_range[0]:g}, {f.kf_range[1]:g}]{'' if f.kf_identified else ' (base)'} | "
                f"{100 * max(f.loop.velocity_rms):.3f} | {100 * max(c for c in f.loop.current_rms if c is not None):.3f} | "
                f"{f.friction.rms:.4f} | {v.rms_diff:.4f} | {v.rms_measured:.2f} | {v.rms_diff_base:.3f} | {dt:.1f} |"
            )
    # ---------------------------------------------------------------- Z and A at 1 %
    lines += [
        "",
        "## K^P,max of the identified axes at 1 % noise (seed 0) against Table 3.1",
        "",
        "| axis | K^P,max identified | exact | Table 3.1 | K^F,max identified | file's machine | largest relative error of a "
        "loop value | of a friction value | of the friction law i(V) | validation RMS diff / measured RMS |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for axis in "YZA":
        f, _ = run(truth, axis, 0.01, 0)
        e = errors(truth, axis, f)
        loop = max(
            abs(e[k]) for k in ("velocity_pi.kp", "velocity_pi.ti", "current_pi.kp", "velocity_pi.feedback_delay")
        )
        fr = max(abs(e[k]) for k in e if k.startswith("friction."))
        v = f.validation
        lines.append(
            f"| {axis} | {f.kp_max.k_max:.1f} | {f.kp_max.k_exact:.3f} | {TABLE_3_1[axis]} | "
            f"{f.kf_range[1]:g} | {kf_max(truth, thesis_like_setpoints(truth), axis)[0]:g} | {100 * loop:.2g} % | "
            f"{100 * fr:.2g} % | {100 * e['friction law i(V)']:.2g} % | {100 * v.rms_diff / v.rms_measured:.3g} % |"
        )
    lines += [
        "",
        "The dead time is a whole number of velocity-loop periods (125 µs); an error of one period shows as 12.5 %.",
        "",
    ]
    OUT.write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
