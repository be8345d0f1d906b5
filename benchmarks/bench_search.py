"""Search benchmark (issue 6): the thesis's experiments on the thesis-like part with
the Table 3.4 settings, wall time against the thesis's MATLAB times (Table 3.9, §3).

Second table: OGA(b2) in the Rust core against the plain Python/NumPy reference
of benchmarks/reference_oga_b.py (same algorithm, same settings, same process):
on a short case (measured in full) and on the whole part (the reference runs
its first REFERENCE_DECISIONS decisions and is extrapolated per decision, or
in full with --full-reference, several minutes). The reference's schedule is
compared with the core's on every decision it made.

Run: python benchmarks/bench_search.py [--full-reference]   (prints Markdown tables)
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import oga_rs  # noqa: E402
from benchmarks.reference_oga_b import from_setpoints, oga_b2  # noqa: E402
from oga_rs import search  # noqa: E402

THESIS_S = {"r0": 3 * 86400, "a2": 12.5 * 60, "a3": 2260 * 60, "b2": 6.5 * 3600, "b3": 45.5 * 3600}
TARGET_S = {"r0": 60, "a2": 2, "a3": 60, "b2": 5, "b3": 30}
#: Decisions of the NumPy reference timed on the whole part (then extrapolated).
REFERENCE_DECISIONS = 100


def main() -> None:
    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yza.cl"), feed=3.0)
    rows = [
        "| case | settings | mean abs eps_C (µm) | time (s) | target (s) | thesis MATLAB | speed-up |",
        "|---|---|---|---|---|---|---|",
    ]
    t0 = time.perf_counter()
    r0 = search.best_fixed(m, sp)
    t_r0 = time.perf_counter() - t0
    kp0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kp_")}
    kf0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kf_")}
    cases = [("r0", f"grid 0.1 x 0.01, {r0.counts['method']}", r0, t_r0)]
    for name, fn, gains in (
        ("a2", search.oga_a, "kf"),
        ("a3", search.oga_a, "both"),
        ("b2", search.oga_b, "kf"),
        ("b3", search.oga_b, "both"),
    ):
        t0 = time.perf_counter()
        res = fn(m, sp, gains=gains, initial_kp=kp0, initial_kf=kf0)
        cases.append((name, f"p0={res.config['p0']}, T0={res.config['t0']}", res, time.perf_counter() - t0))
    for name, settings, res, t in cases:
        thesis = THESIS_S[name]
        rows.append(
            f"| {name} | {settings} | {res.mean_abs_um:.3f} | {t:.2f} | < {TARGET_S[name]} | {thesis / 3600:.1f} h | {thesis / t:,.0f}x |"
        )
    rows.append("")
    rows.append(
        f"{sp.height} samples at Te = {m.te * 1e3:g} ms; times include the final re-simulation and contour evaluation."
    )
    rows.append("")
    b2 = next(res for name, _, res, _ in cases if name == "b2")
    rows += reference_ratio(m, sp, b2, full="--full-reference" in sys.argv)
    print("\n".join(rows))


def _load() -> str:
    la = os.getloadavg()
    return f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} on {os.cpu_count() or 0} cores"


def _agree(core: search.SearchResult, ref, decisions: int) -> bool:
    """The reference's K^F equals the core's at every instant it decided."""
    return all(
        np.array_equal(ref.kf[a][:decisions], core.schedule[f"kf_{a}"].to_numpy()[:decisions])
        for a in core.config["axes"]
    )


def reference_ratio(m, sp, b2_full, full: bool) -> list[str]:
    """OGA(b2): core search time vs the NumPy reference's, both without the
    reference-path construction and the final re-simulation."""
    tool = oga_rs.Tool.ball(5.0)
    rows = [
        "OGA(b2), Rust core vs the plain Python/NumPy reference (benchmarks/reference_oga_b.py), same process:",
        "",
        "| case | settings | decisions | Rust core (s) | NumPy reference (s) | ratio | same schedule |",
        "|---|---|---|---|---|---|---|",
    ]
    # Short case: 60 samples into the first curved portions (tests/test_reference_oga.py).
    short = oga_rs.plan(
        m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yza.cl").slice(6, 24), feed=3.0
    ).head(60)
    cfg = search.OgaConfig(p0=5, t0=search.BEST_T0_B["kf"], horizon=25)
    runs = [search.oga_b(m, short, gains="kf", tool=tool, config=cfg) for _ in range(7)]
    t_rust = statistics.median(r.wall_time_s for r in runs)
    core = runs[0]
    q, contour = from_setpoints(m, short, tool)
    ref = oga_b2(
        m,
        q,
        contour,
        core.config["axes"],
        core.config["initial_kp"],
        core.config["initial_kf"],
        p0=5,
        t0=cfg.t0,
        horizon=25,
    )
    rows.append(
        f"| short ({short.height} samples) | p0=5, T0={cfg.t0}, N=25 | {ref.decisions} | {t_rust:.4f} | {ref.wall_s:.2f} "
        f"| {ref.wall_s / t_rust:,.0f}x | {'yes' if _agree(core, ref, ref.decisions) else 'NO'} |"
    )
    # Whole part, same settings and initial gains as the b2 row above.
    c = b2_full.config
    q, contour = from_setpoints(m, sp, tool)
    limit = None if full else REFERENCE_DECISIONS
    ref = oga_b2(
        m,
        q,
        contour,
        c["axes"],
        c["initial_kp"],
        c["initial_kf"],
        p0=c["p0"],
        t0=c["t0"],
        horizon=c["horizon"],
        max_decisions=limit,
    )
    total = sp.height - 1
    t_ref = ref.wall_s * total / ref.decisions
    how = "measured" if ref.decisions == total else f"extrapolated from {ref.decisions} decisions"
    rows.append(
        f"| whole part ({sp.height} samples) | p0={c['p0']}, T0={c['t0']}, N={c['horizon']} | {total} | {b2_full.wall_time_s:.2f} "
        f"| {t_ref:.0f} ({how}) | {t_ref / b2_full.wall_time_s:,.0f}x | {'yes' if _agree(b2_full, ref, ref.decisions) else 'NO'} "
        f"(first {ref.decisions}) |"
    )
    rows += [
        "",
        f"Reference time split on the whole part: drive {ref.time_drive_s / ref.wall_s:.0%} (plain-Python drive of "
        f"benchmarks/reference_drive.py), contour error and choice {ref.time_contour_s / ref.wall_s:.0%} (NumPy). {_load()} at the end.",
    ]
    return rows


if __name__ == "__main__":
    main()
