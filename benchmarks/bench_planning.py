"""Feedrate-planning benchmark and thesis-like check (thesis §1.4, Fig 3.1).

Run: ``.venv/bin/python benchmarks/bench_planning.py``. Prints:
* the table of fixtures/parts/README.md: every bundled part at T_e = 6 ms and
  1 ms with the default spline interpolation (samples, cycle time, V/A lower
  bound, ratio, spline deviation from the block chords), plus
  ``thesis_like_yza`` with ``interpolation="linear"`` for comparison;
* the time to plan a 100 000-block 5-axis G1 path to setpoints (target < 2 s);
* sample counts of a synthetic thesis-like part (≈101 mm profile along Y,
  ball r = 5 mm, tilt 5°, F = 3 m/min, only Y, Z, A moving) at T_e = 6 ms and
  1 ms (thesis: 852 and about 4965 samples; the thesis part's geometry is not
  published, so only the order of magnitude can be compared);
* cycle time vs the V/A-only lower bound.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import polars as pl

import oga_rs


def thesis_like_part(step: float = 0.05, r: float = 5.0, tilt_deg: float = 5.0) -> pl.DataFrame:
    """A free-form profile z = g(y) over 101 mm, ball tool r, tool axis = the
    surface normal tilted by `tilt_deg` about the feed-normal axis (yaw 0), C_L
    at the ball tip. Curvature up to about 0.1 mm⁻¹ (several portions)."""
    y = np.arange(0.0, 101.0 + 1e-9, step)
    k1, k2 = 2 * math.pi / 45.0, 2 * math.pi / 24.0
    g = 3.0 * np.sin(k1 * y) + 0.8 * np.sin(k2 * y + 0.7)
    dg = 3.0 * k1 * np.cos(k1 * y) + 0.8 * k2 * np.cos(k2 * y + 0.7)
    n = np.stack([np.zeros_like(y), -dg, np.ones_like(y)], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    th = math.radians(tilt_deg)
    # rotate n about x (t = f x n) by the tilt
    u = np.stack(
        [
            np.zeros_like(y),
            n[:, 1] * math.cos(th) - n[:, 2] * math.sin(th),
            n[:, 1] * math.sin(th) + n[:, 2] * math.cos(th),
        ],
        axis=1,
    )
    cc = np.stack([np.zeros_like(y), y, g], axis=1)
    cl = cc + r * n - r * u
    return pl.DataFrame(
        {
            "block": np.arange(len(y)),
            "line": np.arange(len(y)) + 1,
            "x": cl[:, 0],
            "y": cl[:, 1],
            "z": cl[:, 2],
            "i": u[:, 0],
            "j": u[:, 1],
            "k": u[:, 2],
            "feed": pl.Series([None] * len(y), dtype=pl.Float64),
        }
    )


def long_5axis_path(n: int = 100_000, step: float = 0.1) -> pl.DataFrame:
    """n blocks of about `step` mm: a slow spiral in X-Y with Z waves, A and C moving."""
    s = np.arange(n) * step
    x = 60.0 * np.cos(s / 200.0)
    y = 60.0 * np.sin(s / 200.0)
    z = 2.0 * np.sin(s / 15.0)
    a = np.radians(-20.0 - 10.0 * np.sin(s / 300.0))
    c = np.radians(s / 10.0)
    return pl.DataFrame(
        {"x": x, "y": y, "z": z, "i": np.sin(a) * np.sin(c), "j": np.sin(a) * np.cos(c), "k": np.cos(a)}
    )


PARTS = Path(__file__).resolve().parent.parent / "fixtures" / "parts"


def bundled_table(m: oga_rs.Machine) -> None:
    print(
        "| part | interpolation | Te (ms) | samples | cycle time (s) | V/A lower bound (s) | ratio | LP sections | max deviation (mm) | planned in (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    cases = [
        (n, te, "spline")
        for n in ("thesis_like_yza", "thesis_like_yz_3axis", "freeform_5axis")
        for te in (0.006, 0.001)
    ]
    cases.append(("thesis_like_yza", 0.006, "linear"))
    for name, te, interp in cases:
        tp = oga_rs.read_toolpath(PARTS / f"{name}.cl")
        t0 = time.perf_counter()
        _, rep = oga_rs.plan(m, tp, feed=3.0, te=te, return_report=True, interpolation=interp)
        dt = time.perf_counter() - t0
        print(
            f"| {name} | {interp} | {te * 1000:.0f} | {rep.n_samples} | {rep.cycle_time:.3f} | {rep.lower_bound_time:.3f} | "
            f"{rep.ratio:.2f} | {rep.lp_sections}/{rep.sections} | {rep.max_deviation:.2e} | {dt:.2f} |"
        )


def main() -> None:
    m = oga_rs.Machine.mikron_ucp710()
    bundled_table(m)
    part = thesis_like_part()
    for te in (0.006, 0.001):
        t0 = time.perf_counter()
        sp, rep = oga_rs.plan(m, part, feed=3.0, te=te, return_report=True)
        dt = time.perf_counter() - t0
        moving = [c for c in "XYZAC" if float(sp[c].max() - sp[c].min()) > 1e-9]
        print(
            f"thesis-like part, Te = {te * 1000:.0f} ms: {rep.n_samples} samples, cycle {rep.cycle_time:.3f} s, "
            f"V/A lower bound {rep.lower_bound_time:.3f} s, ratio {rep.ratio:.3f}, T_f {rep.filter_time:.3f} s, "
            f"rounds {rep.iterations}, moving axes {''.join(moving)}, planned in {dt:.3f} s"
        )
        print(rep.utilisation.select("axis", "v_ratio", "a_ratio", "j_ratio"))
    path = long_5axis_path()
    oga_rs.plan(m, path.head(1000), feed=3.0)  # warm-up
    t0 = time.perf_counter()
    sp, rep = oga_rs.plan(m, path, feed=3.0, return_report=True)
    dt = time.perf_counter() - t0
    print(
        f"100000-block 5-axis path ({rep.path_length:.0f} mm): {rep.n_samples} samples, planned in {dt:.3f} s "
        f"(target < 2 s); cycle {rep.cycle_time:.2f} s vs lower bound {rep.lower_bound_time:.2f} s (ratio {rep.ratio:.3f}), "
        f"LP sections {rep.lp_sections}/{rep.sections}"
    )


if __name__ == "__main__":
    main()
