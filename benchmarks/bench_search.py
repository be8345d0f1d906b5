"""Search benchmark (issue 6): the thesis's experiments on the thesis-like part with
the Table 3.4 settings, wall time against the thesis's MATLAB times (Table 3.9, §3).

Run: python benchmarks/bench_search.py   (prints a Markdown table)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import oga_rs  # noqa: E402
from oga_rs import search  # noqa: E402

THESIS_S = {"r0": 3 * 86400, "a2": 12.5 * 60, "a3": 2260 * 60, "b2": 6.5 * 3600, "b3": 45.5 * 3600}
TARGET_S = {"r0": 60, "a2": 2, "a3": 60, "b2": 5, "b3": 30}


def main() -> None:
    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yza.cl"), feed=3.0)
    rows = ["| case | settings | mean abs eps_C (µm) | time (s) | target (s) | thesis MATLAB | speed-up |", "|---|---|---|---|---|---|---|"]
    t0 = time.perf_counter()
    r0 = search.best_fixed(m, sp)
    t_r0 = time.perf_counter() - t0
    kp0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kp_")}
    kf0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kf_")}
    cases = [("r0", f"grid 0.1 x 0.01, {r0.counts['method']}", r0, t_r0)]
    for name, fn, gains in (("a2", search.oga_a, "kf"), ("a3", search.oga_a, "both"), ("b2", search.oga_b, "kf"), ("b3", search.oga_b, "both")):
        t0 = time.perf_counter()
        res = fn(m, sp, gains=gains, initial_kp=kp0, initial_kf=kf0)
        cases.append((name, f"p0={res.config['p0']}, T0={res.config['t0']}", res, time.perf_counter() - t0))
    for name, settings, res, t in cases:
        thesis = THESIS_S[name]
        rows.append(f"| {name} | {settings} | {res.mean_abs_um:.3f} | {t:.2f} | < {TARGET_S[name]} | {thesis / 3600:.1f} h | {thesis / t:,.0f}x |")
    rows.append("")
    rows.append(f"{sp.height} samples at Te = {m.te * 1e3:g} ms; times include the final re-simulation and contour evaluation.")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
