"""Speed of the K^F,max procedure (2.42)–(2.43) on the thesis-like part
(issue 5: under 2 s), with the values next to Table 3.1.

Run: .venv/bin/python benchmarks/bench_kfmax.py [--scan]   (after `make build`).
Setpoints: oga_rs.plan of fixtures/parts/thesis_like_yza.cl at 3 m/min,
Te = 6 ms. Default grid: each axis's K^P range step 0.1, K^F step 0.01 up
to 3.0. Time = Y, Z and A together through the Python API, median of 3; CPU =
process time of all threads (the fair figure on a shared machine: with
RAYON_NUM_THREADS=1 it is the single-core cost).
`--scan` also times the literal step-by-step search (slow). Prints only.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import oga_rs
from oga_rs.constraints import kf_max

ROOT = Path(__file__).resolve().parent.parent
TABLE_3_1 = {"Y": 1.08, "Z": 1.95, "A": 1.52}


def run(m, sp, friction, search):
    t0, c0 = time.perf_counter(), time.process_time()
    res = {a: kf_max(m, sp, a, friction=friction, search=search) for a in "YZA"}
    return time.perf_counter() - t0, time.process_time() - c0, res


def main() -> None:
    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(m, oga_rs.read_toolpath(ROOT / "fixtures/parts/thesis_like_yza.cl"), feed=3.0)
    print(f"thesis-like part: {sp.height} samples at 6 ms; threads: {os.cpu_count()}")
    searches = ["bisect"] + (["scan"] if "--scan" in sys.argv else [])
    for search in searches:
        for friction in (False, True):
            reps = 3 if search == "bisect" else 1
            times, cpus, res = [], [], None
            for _ in range(reps):
                dt, cpu, res = run(m, sp, friction, search)
                times.append(dt)
                cpus.append(cpu)
            vals = "  ".join(
                f"{a}: {res[a][0]:.2f} (Table 3.1: {TABLE_3_1[a]:.2f}; K^P at min: "
                f"{res[a][1].sort('kf_max')['kp'][0]:.1f})"
                for a in "YZA"
            )
            sims = sum(int(res[a][1]["simulations"].sum()) for a in "YZA")
            print(
                f"search={search:6s} friction={friction!s:5s} time {statistics.median(times):.2f} s, CPU {statistics.median(cpus):.2f} s ({sims} simulations)  {vals}"
            )


if __name__ == "__main__":
    main()
