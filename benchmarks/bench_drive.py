"""Drive-simulation benchmark (issue 2): Rust core vs the plain Python reference.

Prints a Markdown table. Run: python benchmarks/bench_drive.py
(from the repository root, after `make build`).
"""

from __future__ import annotations

import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import oga_rs  # noqa: E402
from benchmarks.reference_drive import ReferenceDrive  # noqa: E402


def median_time(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> str:
    m = oga_rs.Machine.mikron_ucp710()
    n = 852
    t = np.arange(n) * m.te
    cols = {a: np.zeros(n) for a in oga_rs.AXES}
    for i, a in enumerate(("Y", "Z", "A")):
        cols[a] = (5.0 + i) * np.sin(np.arange(n) * 0.01 * (i + 1))
    sp = pl.DataFrame({"t": t, **cols})
    gains = dict(kp={"Y": 1.2, "Z": 1.8, "A": 1.0}, kf={"Y": 0.9, "Z": 0.8, "A": 0.9})
    rust = median_time(lambda: oga_rs.simulate(m, sp, axes=("Y", "Z", "A"), **gains), 20)

    def reference():
        for a in ("Y", "Z", "A"):
            ReferenceDrive(m, a, m.te).simulate(
                cols[a], np.full(n, gains["kp"][a]), np.full(n, gains["kf"][a]), np.ones(n)
            )

    ref = median_time(reference, 1)
    core = subprocess.run(
        ["cargo", "run", "--release", "--quiet", "--example", "bench_drive"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    figures = dict(line.split() for line in core.strip().splitlines())
    rows = [
        "| benchmark | time | target | reference (plain Python) | ratio |",
        "|---|---|---|---|---|",
        f"| 3 axes x 852 samples, `oga_rs.simulate` (incl. DataFrame) | {rust * 1e3:.2f} ms | < 10 ms | {ref * 1e3:.0f} ms | {ref / rust:.0f}x |",
        f"| 3 axes x 852 samples, Rust core only | {float(figures['full_3axes_852_ms']):.2f} ms | < 10 ms | | |",
        f"| 1 axis, 25-sample horizon from a snapshot, Rust core | {float(figures['horizon_1axis_25_us']):.1f} µs | < 50 µs | | |",
        "",
        "Fast velocity step (regrouped current step, flat current-limit segment read directly) against the same "
        "equations in their plain order (`drive::plain`, ≤ 1e-12 mm apart, tested), timed interleaved in one process, best of 9:",
        "",
        "| case | fast | plain order | speed-up |",
        "|---|---|---|---|",
        f"| 1 axis, 25-sample horizon from a snapshot | {float(figures['horizon_fast_us']):.1f} µs | {float(figures['horizon_plain_us']):.1f} µs | "
        f"{float(figures['horizon_plain_us']) / float(figures['horizon_fast_us']):.2f}x |",
        f"| 3 axes x 852 samples, one after the other | {float(figures['sequential_3axes_fast_ms']):.2f} ms | {float(figures['sequential_3axes_plain_ms']):.2f} ms | "
        f"{float(figures['sequential_3axes_plain_ms']) / float(figures['sequential_3axes_fast_ms']):.2f}x |",
        "",
        f"machine: {platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores, Python {platform.python_version()}",
    ]
    text = "\n".join(rows)
    print(text)
    return text


if __name__ == "__main__":
    main()
