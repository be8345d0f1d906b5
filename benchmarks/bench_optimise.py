"""Whole-trajectory optimiser (issue 8) against r0, OGA(a2/a3) and OGA(b2/b3).

For each bundled part: r0 (best fixed gains), OGA(a2)/(a3) at Ra3 (T0 = 0.1),
OGA(b2) at Rb4 (T0 = 0.001) and OGA(b3) at Rb3 (T0 = 0.01) (the thesis's best
cases of Table 3.9), then `search.optimise(gains="both")` warm-started from
r0 and from OGA(b3). Mean |ε_C| (3.4) in µm, change against r0, wall time.
Times are on whatever machine runs it (noisy on a shared one).
Writes benchmarks/results/optimise_<part>.md per part.

For freeform_5axis a second table compares the scalable combination step with the
exhaustive product on reduced 5-axis problems (gap in % of cost, median decision).

Run: python benchmarks/bench_optimise.py [--parts thesis_like_yza,...] [--r0 best|table] [--no-gap]
(--r0 table: Table 3.2's gains instead of the best-fixed grid search, faster.)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import oga_rs  # noqa: E402
from oga_rs import search  # noqa: E402

# name: (Te, tilt of the tool (deg), axes, what is too slow for this script on 2 cores)
PARTS = {
    "thesis_like_yza": (0.006, 5.0, None, ()),
    "thesis_like_yz_3axis": (0.001, 0.0, ("Y", "Z"), ()),
    # 5 axes: r0, OGA(a3) and OGA(b3) run with the scalable combination step
    # (block-coordinate descent over the axes above 2e4 combinations per decision).
    "freeform_5axis": (0.006, 12.0, None, ()),
}


# The search defaults before issue 18's last change (every stage converging at min_step,
# each starting at the full step), for the strict-rule comparison row.
PLAIN_STAGES = {"early_min_step": 0.0, "stage_step": 1.0}


def _combination_note(res: search.SearchResult) -> str:
    c = res.counts
    if "descent_decisions" not in c:
        return str(c.get("method", ""))
    note = f"{c['exhaustive_decisions']} exhaustive / {c['descent_decisions']} descent decisions"
    if c["descent_decisions"]:
        note += f" ({c['descent_sweeps'] / c['descent_decisions']:.2f} sweeps each)"
    return note + f", {c['evaluated_combinations']:,} combinations"


def gap_rows(m: oga_rs.Machine, samples: int = 300) -> list[str]:
    """The scalable combination against the exhaustive product on reduced 5-axis problems
    (the first `samples` setpoints of freeform_5axis, grids small enough to enumerate):
    per decision, the gap of the descent's horizon cost (2.23) to the exhaustive optimum,
    in % of that optimum; for r0 the gap of the grid descent's mean |ε_C| to the full
    enumeration of a reduced grid."""
    sp = oga_rs.plan(m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "freeform_5axis.cl"), feed=3.0).head(samples)
    kw = {"tilt_deg": 12.0}
    rows = [
        f"### Gap vs exhaustive on reduced 5-axis problems (freeform_5axis, first {sp.height} samples, 5 moving axes)",
        "",
        "| case | reduced problem | decisions compared | median gap | mean gap | max gap | decisions with a gap | worse than holding | time, descent + check (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for case, fn, gains, p0, t0 in (
        ("OGA(a2)", search.oga_a, "kf", 10, 0.1),
        ("OGA(a3)", search.oga_a, "both", 3, 0.1),
        ("OGA(a3)", search.oga_a, "both", 4, 0.1),
        ("OGA(b3)", search.oga_b, "both", 3, 0.01),
        ("OGA(b3)", search.oga_b, "both", 3, 0.1),
    ):
        t = time.perf_counter()
        res = fn(m, sp, gains=gains, config=search.OgaConfig(p0=p0, t0=t0, combination="descent", gap_check=True), **kw)
        g = res.counts["gap"]
        rows.append(
            f"| {case} | p0 = {p0} ({p0 ** (2 if gains == 'both' else 1)}^5 combinations), T0 = {t0:g} | {g['decisions']} | {g['median_pct']:.3f} % | "
            f"{g['mean_pct']:.3f} % | {g['max_pct']:.3f} % | {g['differ_fraction'] * 100:.1f} % | {g['worse_than_hold']} | {time.perf_counter() - t:.1f} |"
        )
        print(rows[-1], flush=True)
    t = time.perf_counter()
    red = {"dkp": 0.5, "dkf": 0.4}
    exh = search.best_fixed(m, sp, exhaustive_limit=10**9, **red, **kw)
    t_exh = time.perf_counter() - t
    t = time.perf_counter()
    desc = search.best_fixed(m, sp, exhaustive_limit=0, coarse_limit=0, coarse=(2, 2), **red, **kw)
    t_desc = time.perf_counter() - t
    gap = (desc.counts["core_metric_um"] / exh.counts["core_metric_um"] - 1) * 100
    rows.append(
        f"| r0 | grid ΔK^P = 0.5, ΔK^F = 0.4 ({exh.counts['evaluations']:,} combinations) | 1 | {gap:.3f} % | {gap:.3f} % | {gap:.3f} % | "
        f"{'1' if gap > 1e-9 else '0'} of 1 | — | {t_desc:.1f} (exhaustive {t_exh:.1f}) |"
    )
    print(rows[-1], flush=True)
    rows.append("")
    return rows


def run_part(
    m: oga_rs.Machine,
    name: str,
    r0_mode: str,
    r0: search.SearchResult | None = None,
    optimise_only: bool = False,
) -> list[str]:
    """Rows of one part; `r0` (best fixed gains on the same setpoints) is reused when given."""
    te, tilt, axes, too_slow = PARTS[name]
    if "best_fixed" in too_slow:
        r0_mode = "table"
    sp = oga_rs.plan(m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / f"{name}.cl"), feed=3.0, te=te)
    kw = {"tilt_deg": tilt, "axes": axes}
    rows = [
        f"### {name}: {sp.height} samples at Te = {te * 1e3:g} ms, tilt {tilt:g}°",
        "",
        "| case | mean abs eps_C (µm) | vs r0 | vs initial gains | wall (s) | CPU (s) | load (1 min) | ended (UTC) | notes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    cpu_r0 = None
    if r0 is None:
        c0 = time.process_time()
        r0 = search.best_fixed(m, sp, **kw) if r0_mode == "best" else search.fixed(m, sp, **kw)
        cpu_r0 = time.process_time() - c0
    elif r0.schedule.height != sp.height:
        raise ValueError(f"the given r0 has {r0.schedule.height} samples, the {name} setpoints {sp.height}")
    t_r0 = r0.wall_time_s
    kp0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kp_")}
    kf0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kf_")}

    def row(case: str, res: search.SearchResult, dt: float, cpu: float | None, notes: str = "") -> None:
        vs = res.vs_initial
        vs_txt = (
            "—" if vs is None else f"{vs * 100:+.1f} %" + (" (worse than its start)" if vs > search.WORSE_RTOL else "")
        )
        cpu_txt = "—" if cpu is None else f"{cpu:.1f}"
        rows.append(
            f"| {case} | {res.mean_abs_um:.3f} | {(res.mean_abs_um / r0.mean_abs_um - 1) * 100:+.1f} % | {vs_txt} | {dt:.1f} | {cpu_txt} | {os.getloadavg()[0]:.1f} | {time.strftime('%H:%M:%S', time.gmtime())} | {notes} |"
        )
        print(rows[-1], flush=True)

    row(
        f"r0 ({'best fixed' if r0_mode == 'best' else 'Table 3.2'})",
        r0,
        t_r0,
        cpu_r0,
        f"K^P {kp0}, K^F {kf0}" + (f"; {r0.counts['method']}" if r0_mode == "best" else ""),
    )
    cfg = {"initial_kp": kp0, "initial_kf": kf0}
    b3 = None
    oga_rows = (
        ()
        if optimise_only
        else (
            ("OGA(a2) Ra3", search.oga_a, "kf", 0.1),
            ("OGA(a3) Ra3", search.oga_a, "both", 0.1),
            ("OGA(b2) Rb4", search.oga_b, "kf", 0.001),
            ("OGA(b3) Rb3", search.oga_b, "both", 0.01),
        )
    )
    for case, fn, gains, t0 in oga_rows:
        if case in too_slow:
            rows.append(
                f"| {case} | — | — | — | — | — | — | — | not run: (p0²)^5 combinations per decision (OGA(a3) over the 2e7 limit, OGA(b3) over 8 min in session 3) |"
            )
            continue
        t, c0 = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            # Raw results (no fallback): a worse end shows in the "vs initial gains" column.
            warnings.simplefilter("ignore", search.WorseThanInitialWarning)
            res = fn(m, sp, gains=gains, config=search.OgaConfig(t0=t0), **cfg, **kw)
        row(case, res, time.perf_counter() - t, time.process_time() - c0, _combination_note(res))
        if case.startswith("OGA(b3)"):
            b3 = res
    # The defaults, then the strict per-sample rule (with these search defaults and with
    # the earlier ones), then the reversal rule.
    starts = [
        ("r0", r0, {}),
        ("OGA(b3)", b3, {}),
        ("r0, strict per-sample rule (neighbourhood=0)", r0, {"neighbourhood": 0}),
        (
            "r0, strict rule, early_min_step=0, stage_step=1 (the defaults before)",
            r0,
            {"neighbourhood": 0, **PLAIN_STAGES},
        ),
        ("r0, reversal rule", r0, {"rule": "reversal"}),
    ]
    for label, warm, opts in (s for s in starts if s[1] is not None):
        t, c0 = time.perf_counter(), time.process_time()
        res = search.optimise(m, sp, gains="both", warm_start=warm, **opts, **kw)
        c = res.counts
        row(
            f"optimise from {label}",
            res,
            time.perf_counter() - t,
            time.process_time() - c0,
            f"{c['evaluations']} trials, {c['accepted']} moves, {c['screen_undone']} undone by the exact re-check, "
            f"{c['inadmissible']} rejected by (2.29)-(2.38) {c['inadmissible_by']}, screened window median {c['memory_samples']['median']} samples",
        )
    rows.append("")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default=",".join(PARTS))
    ap.add_argument("--r0", choices=("best", "table"), default="best")
    ap.add_argument("--no-gap", action="store_true", help="skip the gap-vs-exhaustive table on reduced 5-axis problems")
    ap.add_argument(
        "--optimise-only",
        action="store_true",
        help="r0 and the optimiser rows only (no OGA rows, so no start from OGA(b3))",
    )
    args = ap.parse_args(argv)
    m = oga_rs.Machine.mikron_ucp710()
    head = [
        "# Whole-trajectory optimiser vs r0 and OGA (generated by benchmarks/bench_optimise.py)",
        "",
        "Optimiser defaults: three stages of 100, 200, 400 equally timed knots (at most one per 2 samples) "
        "+ 8 knots every 18 ms at each velocity reversal, per gain, K^P and K^F of every axis, steps from 0.1 "
        "down to 1e-4 of the range (stage L from 0.1 * 0.5^L; every stage but the last converges at 3e-3), "
        "trials screened at 1e-6 and accepted moves re-checked exactly, relative rule against the warm start's "
        "worst over +-2 samples (unless the row says otherwise; `neighbourhood=0` is the strict per-sample rule), "
        "200 000 trials at most.",
        f"Started {time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime())} UTC at a machine load (1-min average) of "
        f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; each row says when it ended and the load then. "
        "CPU is the process's user + system time over all threads.",
        "",
    ]
    for name in args.parts.split(","):
        dest = ROOT / "benchmarks" / "results" / f"optimise_{name}.md"
        body = run_part(m, name, args.r0, optimise_only=args.optimise_only)
        if name == "freeform_5axis" and not args.no_gap:
            body += gap_rows(m)
        dest.write_text(
            "\n".join(head + body + [f"Machine load (1-min average) at the end: {os.getloadavg()[0]:.2f}.", ""])
        )
        print(f"wrote {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
