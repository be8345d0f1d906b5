"""Speed of the linear analysis (issue 5: margins and K^P,max of a 4th-order
model in under 1 ms) and of the GPC synthesis.

Run: .venv/bin/python benchmarks/bench_linear.py  (after `make build`).
Times are per call through the Python API (FFI and array conversion included),
best of several repeats of a timed loop; the script prints and makes no
assertion. Recorded output: benchmarks/results/bench_linear.txt.
"""

from __future__ import annotations

import json
import platform
import time
from functools import reduce
from pathlib import Path

import numpy as np

from oga_rs import gpc, linear

ROOT = Path(__file__).resolve().parent.parent
FIX = json.loads((ROOT / "fixtures/expected/linear_models.json").read_text())


def per_call(fn, number: int, repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def main() -> None:
    m33 = FIX["eq_3_3"]
    num, den = np.array(m33["num"]), np.array(m33["den"])
    a = linear.force_integrator(FIX["eq_4_10"]["a"], "ls")
    b = np.array(FIX["eq_4_10"]["b"])
    c = reduce(np.convolve, [[1, -1], [1, -0.8], [1, -0.9]])
    rst = gpc.design(a, b, c, 1, 12, 1, 0.0002)
    w = linear.frequencies(0.006, 1000)
    rows = [
        ("margin, (3.3) 4th order", lambda: linear.margin(num, den, 0.006), 2000),
        ("max_gain, (3.3) (35 grid gains + bisection)", lambda: linear.max_gain(num, den, 0.006), 200),
        ("margin + max_gain, (3.3)", lambda: (linear.margin(num, den, 0.006), linear.max_gain(num, den, 0.006)), 200),
        ("nichols, (3.3), 1000 frequencies", lambda: linear.nichols(num, den, 0.006, w), 500),
        ("identify_arx 3/2/1, 10 000 samples", None, 20),
        ("gpc.design, (4.10) + Table 4.5", lambda: gpc.design(a, b, c, 1, 12, 1, 0.0002), 1000),
        ("gpc.margins, RST loop 7th order", lambda: gpc.margins(rst, a, b, 0.001), 1000),
        ("gpc.lambda_sweep, 100 λ", lambda: gpc.lambda_sweep(a, b, c, 1, 12, 1), 10),
        ("gpc.step, 5000 samples", lambda: gpc.step(rst, a, b, 5000), 50),
    ]
    u = np.where(np.random.default_rng(0).random(10_000) < 0.5, -1.0, 1.0)
    y = linear.lsim(FIX["eq_3_1"]["num"], FIX["eq_3_1"]["den"], u)
    print(
        f"oga-rs linear/gpc benchmark — {platform.processor() or platform.machine()}, Python {platform.python_version()}"
    )
    for name, fn, number in rows:
        if fn is None:
            fn = lambda: linear.identify_arx(u, y, 3, 2, 1)  # noqa: E731
        t = per_call(fn, number)
        print(f"  {name:48s} {t * 1e6:10.1f} µs")


if __name__ == "__main__":
    main()
