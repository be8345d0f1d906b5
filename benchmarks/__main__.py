"""Run every benchmark suite with fixed inputs and record the results.

    python -m benchmarks            (or: make bench)

Each suite is a script in this folder; its stdout goes verbatim into
benchmarks/results/RESULTS.md together with the machine information.
Timings are medians over repeats inside each suite; speed is never asserted
in the tests (machines here are shared and noisy).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SUITES = [
    "bench_drive.py",
    "bench_linear.py",
    "bench_contour.py",
    "bench_planning.py",
    "bench_kfmax.py",
    "bench_search.py",
    "bench_batch.py",
    "bench_readers.py",
    "bench_identify.py",
]


def main() -> int:
    results = HERE / "results"
    results.mkdir(exist_ok=True)
    lines = [
        "# oga-rs benchmark results",
        "",
        f"- date: {_dt.datetime.now().isoformat(timespec='seconds')}",
        f"- machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
        f"- Python {platform.python_version()}",
        "",
    ]
    failed = 0
    for suite in SUITES:
        path = HERE / suite
        if not path.exists():
            continue
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(path)], cwd=ROOT, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        lines += [
            f"## {suite} ({dt:.1f} s)",
            "",
            "```" if "|" not in proc.stdout else "",
            proc.stdout.strip(),
            "```" if "|" not in proc.stdout else "",
            "",
        ]
        if proc.returncode != 0:
            failed += 1
            lines += ["**failed:**", "```", proc.stderr.strip()[-2000:], "```", ""]
        print(f"{suite}: {'ok' if proc.returncode == 0 else 'FAILED'} ({dt:.1f} s)")
    out = results / "RESULTS.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
