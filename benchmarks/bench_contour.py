"""Contour-error benchmark (issue 4): ε_C for 10⁶ samples and the batch entry point.

Targets: full per-sample metric for 10⁶ samples < 0.5 s; batch Σε² ≥ 20 million
point evaluations per second per core. Prints numbers, asserts nothing.

    .venv/bin/python benchmarks/bench_contour.py            # all cores + one core
    RAYON_NUM_THREADS=1 .venv/bin/python benchmarks/bench_contour.py --child
    CPU=1 RAYON_NUM_THREADS=1 .venv/bin/python benchmarks/bench_contour.py --child   # process CPU time

Ratios against the per-sample reference loops (`step`, `step_cc`) in one
process, bit-for-bit checked: `cargo run --release --example bench_contour --
eval-ab` and `-- batch-ab` (RAYON_NUM_THREADS=1 for one core).

Path: a wavy y–z profile (curvature up to ~0.08 mm⁻¹) extended to 10⁶ samples at
0.3 mm (3 m/min at 6 ms), ball r = 5 mm, tilt 5°, the actual path lagging by 4
samples with 5 µm noise.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np


def make_paths(n: int, seed: int = 0):
    s = 0.3 * np.arange(n)
    z = 3.0 * np.sin(s / 12.0) + 1.0 * np.sin(s / 4.0)
    dz = 0.25 * np.cos(s / 12.0) + 0.25 * np.cos(s / 4.0)
    zero = np.zeros(n)
    cc = np.stack([zero, s, z], axis=1)
    f = np.stack([zero, np.ones(n), dz], axis=1)
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    nrm = np.stack([zero, -f[:, 2], f[:, 1]], axis=1)
    t = np.radians(5.0)
    u = np.cos(t) * nrm + np.sin(t) * f
    cl = cc + 5.0 * (nrm - u)
    ref = np.hstack([cl, u])
    rng = np.random.default_rng(seed)
    idx = np.maximum(np.arange(n) - 4, 0)
    act = ref[idx].copy()
    act[:, :3] += rng.normal(scale=0.005, size=(n, 3))
    return np.ascontiguousarray(ref), np.ascontiguousarray(act)


def best_of(fn, repeat=3):
    """Best wall time of `repeat` runs, or, with CPU=1 in the environment, the
    best process CPU time (all threads; with RAYON_NUM_THREADS=1 on a busy
    machine it is the time the work itself took)."""
    clock = time.process_time if os.environ.get("CPU") == "1" else time.perf_counter
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = clock()
        out = fn()
        best = min(best, clock() - t0)
    return best, out


def run(label: str) -> None:
    from oga_rs.contour import ContourReference

    n = 1_000_000
    ref, act = make_paths(n)
    for est in ("exact", "thesis"):
        t_ref, r = best_of(lambda: ContourReference(ref, "ball", 5.0, 5.0, 5.0, 0.0, estimator=est))
        t_eval, d = best_of(lambda: r.evaluate(act))
        print(
            f"[{label}] {est:6s} 1e6 samples: reference {t_ref:.3f} s + evaluate {t_eval:.3f} s = {t_ref + t_eval:.3f} s "
            f"(target < 0.5 s); mean |eps_c| {np.mean(np.abs(d['eps_c'])) * 1e3:.3f} um, not converged {r.n_not_converged}"
        )
        m, h, k0 = 4000, 25, 500_000
        cands = np.ascontiguousarray(np.repeat(act[None, k0 : k0 + h], m, axis=0))
        cands[:, :, 2] += np.linspace(-0.01, 0.01, m)[:, None]
        hist = act[k0 - 200 : k0]
        r.sum_sq_batch(cands, history=hist, start_segment=k0 - 210, start_sample=k0 - 200)  # warm up
        t_b, _ = best_of(
            lambda: r.sum_sq_batch(cands, history=hist, start_segment=k0 - 210, start_sample=k0 - 200), repeat=15
        )
        rate = m * h / t_b
        print(
            f"[{label}] {est:6s} batch {m} candidates x {h}: {t_b * 1e3:.2f} ms, {rate / 1e6:.1f} M point evaluations/s"
        )
        # Other candidate sets (same reference, same start). Candidates that
        # differ smoothly, as the responses to other gains do: each its own
        # 3-D offset curve of up to 10 µm over the horizon. With the 4-sample
        # lag above every actual point sits at a reference vertex, where a few
        # µm along the path decide between two segments and neighbouring
        # candidates disagree (the four-candidate kernel then goes one by
        # one); a drive's lag is not a whole number of samples: also at 4.37.
        rng = np.random.default_rng(2)
        ph = rng.uniform(0, 2 * np.pi, size=(m, 1, 3))
        amp = rng.uniform(-0.01, 0.01, size=(m, 1, 3))
        wave = amp * np.sin(2 * np.pi * np.arange(h)[None, :, None] / h + ph)
        frac = lagged(ref, act, 4.37)
        rough = cands.copy()
        rough[:, :, :3] += np.random.default_rng(1).normal(scale=0.02, size=(m, h, 3))
        for name, base, c in [
            ("own smooth 10 um offsets, lag 4", act, act[None, k0 : k0 + h]),
            ("own smooth 10 um offsets, lag 4.37", frac, frac[None, k0 : k0 + h]),
            ("independent 20 um noise per sample, lag 4", act, None),
        ]:
            if c is None:
                c = rough
            else:
                c = np.repeat(c, m, axis=0)
                c[:, :, :3] += wave
            c = np.ascontiguousarray(c)
            hb = base[k0 - 200 : k0]
            t_c, _ = best_of(
                lambda: r.sum_sq_batch(c, history=hb, start_segment=k0 - 210, start_sample=k0 - 200), repeat=15
            )
            print(f"[{label}] {est:6s} batch, candidates with {name}: {m * h / t_c / 1e6:.1f} M point evaluations/s")


def lagged(ref, act, lag: float):
    """The actual path with a fractional lag: the reference interpolated at
    k − lag (tool axes renormalised), plus the same noise as `act`."""
    n = len(ref)
    k = np.arange(n) - lag
    i0 = np.clip(np.floor(k).astype(int), 0, n - 2)
    w = np.clip(k - i0, 0.0, 1.0)[:, None]
    a = ref[i0] * (1.0 - w) + ref[i0 + 1] * w
    a[:, 3:] /= np.linalg.norm(a[:, 3:], axis=1, keepdims=True)
    a[:, :3] += act[:, :3] - ref[np.maximum(np.arange(n) - 4, 0), :3]
    return np.ascontiguousarray(a)


def main() -> None:
    if "--child" in sys.argv:
        clock = "CPU" if os.environ.get("CPU") == "1" else "wall"
        run(f"{os.environ.get('RAYON_NUM_THREADS', 'all')} thread(s), {clock}")
        return
    print(f"cores: {os.cpu_count()}")
    run("all threads")
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    subprocess.run([sys.executable, __file__, "--child"], env=env, check=True)


if __name__ == "__main__":
    main()
