"""Wall time of a 20-part batch on the local and Dask engines.

20 short parts (windows of 12-15 blocks of the bundled thesis-like and
free-form parts), cases r0 + OGA(b2) with p0 = 3, horizon = 6; fresh output
folders (nothing skipped). Also times the resumed re-run (all 20 skipped).

    .venv/bin/python benchmarks/bench_batch.py [--workers N] [--parts 20] [--scale K]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import oga_rs
from oga_rs import batch

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "parts"
SETTINGS = {"cases": ["r0", "b2"], "config": {"p0": 3, "horizon": 6}}


def make_library(lib: Path, n: int, scale: int = 1) -> None:
    yza = oga_rs.read_toolpath(FIXTURES / "thesis_like_yza.cl")
    free = oga_rs.read_toolpath(FIXTURES / "freeform_5axis.cl")
    for i in range(n):
        src, size, name = (yza, 12 * scale, "yza") if i % 2 == 0 else (free, 15 * scale, "free")
        start = (i // 2) * 3
        oga_rs.write_toolpath(src.slice(start, size), lib / f"{name}_{i:02d}.cl")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--parts", type=int, default=20)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--scale", type=int, default=1, help="blocks per part x this (default 1: 12-15 blocks)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        lib = Path(tmp) / "lib"
        lib.mkdir()
        make_library(lib, args.parts, args.scale)
        print(
            f"{args.parts} parts (x{args.scale} blocks), cases {SETTINGS['cases']}, workers {args.workers}, "
            f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"
        )
        timings = {}
        frames = {}
        for engine in ("local", "dask"):
            out = Path(tmp) / f"out_{engine}"
            t0 = time.perf_counter()
            df = batch.run_batch(lib, SETTINGS, out_dir=out, engine=engine, workers=args.workers, progress=False)
            timings[engine] = time.perf_counter() - t0
            frames[engine] = df
            counts = batch.last_run_counts()
            t0 = time.perf_counter()
            batch.run_batch(lib, SETTINGS, out_dir=out, engine=engine, workers=args.workers, progress=False)
            resumed = time.perf_counter() - t0
            task_s = df["time_s"].sum()
            print(
                f"{engine:5s}: {timings[engine]:6.2f} s wall  (sum of case times {task_s:6.2f} s, "
                f"{counts['failed']} failed; resumed re-run {resumed:.2f} s)"
            )
        cols = ["part", "case", "mean_abs_um"]
        same = frames["local"].select(cols).equals(frames["dask"].select(cols))
        print(f"dask / local: {timings['dask'] / timings['local']:.2f}; identical metrics: {same}")


if __name__ == "__main__":
    main()
