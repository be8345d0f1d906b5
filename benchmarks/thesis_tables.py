"""Regenerate the thesis's OGA experiment tables on the thesis-like part.

Tables 3.8/3.9 (T0 sweeps Ra1-Ra5, Rb1-Rb5 for a1-a3, b1-b3 against r0, with
times; best case per method against the thesis's MATLAB times), 3.10 (k_l),
3.11 (horizon N), 3.12 (λ^F), 4.2 (global gain, a4/b4 T0 sweeps) and 4.7 (P+FFW
vs GPC at 1 ms), with the thesis's values next to ours. Writes
benchmarks/results/thesis_tables.md (several minutes on 2 cores).

Run: python benchmarks/thesis_tables.py [--quick | --table-4-7 | --friction-variants [NAME ...]]
(--quick: r0 = Table 3.2's gains instead of the grid search, fewer cases;
--table-4-7: only the Table 4.7 analogue, printed, nothing written;
--friction-variants: r0, OGA(a1-a4), OGA(b1-b4) at the thesis's best T0 of
Table 3.9, the optimiser and Table 3.1's K^F,max for the friction variants of
the machine file (stiction, compensated, regularised) and the stiction model on
a reference planned with jerk headroom ("headroom": every J^max × 0.4 for
planning, the full limits for the response) side by side, written to
benchmarks/results/friction_variants.md; each variant's rows are also cached in
benchmarks/results/friction_variants/<name>.json so that the variants can run
one at a time.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import oga_rs  # noqa: E402
from oga_rs import search  # noqa: E402

T0_A = {"Ra1": 1.0, "Ra2": 0.2, "Ra3": 0.1, "Ra4": 0.05, "Ra5": 0.01}
T0_B = {"Rb1": 0.1, "Rb2": 0.05, "Rb3": 0.01, "Rb4": 0.001, "Rb5": 0.0001}
# Table 3.8 (mean |eps|, µm); r0 = 14.4.
THESIS_3_8 = {
    "a1": [4.9, 9.4, 10.6, 12.4, 12.8],
    "a2": [12.2, 2.8, 1.4, 3.5, 4.2],
    "a3": [4.2, 1.2, 0.7, 2.3, 3.5],
    "b1": [17.1, 4.2, 4.8, 12.3, 12.5],
    "b2": [18.6, 10.4, 6.3, 0.68, 3.8],
    "b3": [10.2, 2.1, 0.23, 0.4, 2.5],
    # Table 4.2 (global gain, range of Table 4.1: K^global,min = 0.5).
    "a4": [7.2, 3.6, 3.3, 4.2, 8.7],
    "b4": [25.6, 13.1, 5.7, 3.0, 11.7],
}
# Table 3.9 / DIGEST.md: MATLAB computation time per run, s.
THESIS_TIME_S = {
    "a1": 750,
    "a2": 750,
    "a3": 2260 * 60,
    "a4": 750,
    "b1": 6.5 * 3600,
    "b2": 6.5 * 3600,
    "b3": 45.5 * 3600,
    "b4": 400 * 60,
}
# Table 3.10 (OGA(a2) Ra3, k_l) and Table 3.11 (OGA(b1) Rb2, N).
THESIS_3_10 = {0.1: 5.7, 0.3: 1.4, 0.8: 1.4}
THESIS_3_11 = {5: 4.7, 25: 4.2, 50: 4.8, 100: 6.2}
GAINS = {"1": "kp", "2": "kf", "3": "both", "4": "global"}


def table_4_7() -> list[str]:
    """Table 4.7 analogue: 3-axis part at Te = 1 ms, P+FFW (f1a, + OGA(a4) f1b) vs GPC
    (RST of (4.11), f2a, + OGA(a4) f2b), OGA(a4) with T0 = 1 and K^global,min = 0.9 (Table 4.6)."""
    from oga_rs import gpc

    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(
        m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yz_3axis.cl"), feed=3.0, te=0.001
    )
    axes = ("Y", "Z")
    rst = gpc.design_table_4_5(axes)  # (4.10) with an exact integrator, Table 4.5 (λ*_Y = 0.0002, λ*_Z = 0.001)
    common = dict(tilt_deg=0.0, axes=axes)
    rows = [
        "## Table 4.7 analogue: P+FFW vs GPC, 3-axis part at Te = 1 ms",
        "",
        f"{sp.height} samples (thesis 4965), vertical tool (tilt 0), friction on. OGA(a4): Table 3.4 settings, T0 = 1 (Ra1), "
        "K^global,min = 0.9 (Table 4.6).",
        "",
        "| case | thesis (µm) | oga-rs (µm) | vs f1a | vs f2a | K^global range (Y; Z) | time (s) |",
        "|---|---|---|---|---|---|---|",
    ]

    def row(name, thesis, res, dt, ref1, ref2=None, ranges=None):
        rel = lambda ref: f"{(1 - res.mean_abs_um / ref) * 100:+.1f} %" if ref else ""  # noqa: E731
        rng = "; ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in ranges.values()) if ranges else ""
        rows.append(f"| {name} | {thesis} | {res.mean_abs_um:.3f} | {rel(ref1)} | {rel(ref2)} | {rng} | {dt:.2f} |")

    t = time.perf_counter()
    f1a = search.best_fixed(m, sp, **common)
    dt = time.perf_counter() - t
    kp0 = {a: float(f1a.schedule[f"kp_{a}"][0]) for a in axes}
    kf0 = {a: float(f1a.schedule[f"kf_{a}"][0]) for a in axes}
    row(
        f"f1a P+FFW, best fixed gains (searched: K^P {', '.join(f'{kp0[a]:g}' for a in axes)}, K^F {', '.join(f'{kf0[a]:g}' for a in axes)})",
        0.46,
        f1a,
        dt,
        None,
    )
    ref1 = f1a.mean_abs_um
    f1b_low = None
    for kmin, label in ((0.9, "f1b P+FFW + OGA(a4)"), (0.5, "(f1b with K^global,min = 0.5 of Table 4.1)")):
        t = time.perf_counter()
        f1b = search.oga_a(
            m,
            sp,
            gains="global",
            initial_kp=kp0,
            initial_kf=kf0,
            config=search.OgaConfig(t0=1.0, kglobal_min=kmin),
            **common,
        )
        row(
            label,
            0.38 if kmin == 0.9 else "",
            f1b,
            time.perf_counter() - t,
            ref1,
            ranges={a: tuple(v) for a, v in f1b.config["kglobal_ranges"].items()},
        )
        f1b_low = f1b
    t = time.perf_counter()
    f2a = search.fixed(m, sp, rst=rst, **common)
    row("f2a GPC (RST from (4.10), Table 4.5), K^global = 1", 0.23, f2a, time.perf_counter() - t, ref1)
    t = time.perf_counter()
    f2b = search.oga_a(m, sp, gains="global", rst=rst, config=search.OgaConfig(t0=1.0, kglobal_min=0.9), **common)
    row(
        "f2b GPC + OGA(a4)",
        0.14,
        f2b,
        time.perf_counter() - t,
        ref1,
        f2a.mean_abs_um,
        {a: tuple(v) for a, v in f2b.config["kglobal_ranges"].items()},
    )
    _, rng = gpc.global_gain_range(m, sp, rst, axes, kglobal_min=0.9)
    rows += [
        "",
        "K^global ranges: P+FFW by (4.4) with Table 3.1's K^P,max, K^F,max and the f1a gains; GPC by Ch.4 §3.2: "
        + "; ".join(
            f"{r['axis']}: stability (2.28) {r['k_stability']:g} ({r['binding_stability']}), closed-loop limits "
            f"{r['k_kinematic']:g} ({r['binding_kinematic'] or 'none binding'})"
            for r in rng.iter_rows(named=True)
        )
        + " (thesis Table 4.6: P+FFW [0.9, 1.16], [0.9, 1.25]; GPC [0.9, 1.62], [0.9, 1.24]). f2b's time includes the range computation.",
        myopia_note(sp, f1a, f1b_low),
        "",
    ]
    return rows


# Table 3.9: the thesis's best T0 per method (Table 3.8 / 4.2).
THESIS_BEST_T0 = {
    "a1": ("Ra1", 1.0),
    "a2": ("Ra3", 0.1),
    "a3": ("Ra3", 0.1),
    "a4": ("Ra3", 0.1),
    "b1": ("Rb2", 0.05),
    "b2": ("Rb4", 0.001),
    "b3": ("Rb3", 0.01),
    "b4": ("Rb4", 0.001),
}
TABLE_3_1_KF_MAX = {"Y": 1.08, "Z": 1.95, "A": 1.52}
# Not a friction variant: the stiction model on setpoints planned with every
# J^max scaled by this factor (the response is still judged against the full
# limits of Table 2.2). Fig 2.12: K^F,max grows with the reference's jerk
# headroom; 0.4 is the smallest headroom on a 0.1 grid at which (2.42)-(2.43)
# gives Table 3.1's K_Y^F,max on this part (1.02 at 0.4, 0.75 at 0.5).
HEADROOM_JERK_SCALE = 0.4
VARIANTS = ("stiction", "compensated", "regularised", "headroom")
VARIANT_LABEL = {
    "stiction": "stiction, no compensation (today)",
    "compensated": "stiction, tuned compensation",
    "regularised": "regularised (A.9), no compensation",
    "headroom": f"stiction, reference planned at {HEADROOM_JERK_SCALE:g}·J^max",
}


def friction_variant_rows(variant: str) -> dict:
    """All numbers of one friction variant on the thesis-like part (machine read
    from the fixture file, so freshly tuned values count without a rebuild);
    "headroom" keeps the stiction model and plans the setpoints with
    HEADROOM_JERK_SCALE·J^max."""
    import json

    import numpy as np

    from oga_rs.constraints import kf_max, utilisation

    m = oga_rs.Machine.from_toml(ROOT / "fixtures" / "machines" / "mikron_ucp710.toml")
    planner = m
    if variant == "headroom":
        planner = m.with_values(
            {f"axes.{a}.limits.j_max": m.axis(a)["limits"]["j_max"] * HEADROOM_JERK_SCALE for a in m.axes}
        )
    else:
        m = m.with_friction(variant)
    sp = oga_rs.plan(planner, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yza.cl"), feed=3.0)
    out: dict = {"variant": variant, "samples": sp.height}
    t = time.perf_counter()
    r0 = search.best_fixed(m, sp)
    out["r0"] = {
        "mean": r0.mean_abs_um,
        "time": time.perf_counter() - t,
        "kp": {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kp_")},
        "kf": {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kf_")},
    }
    u = utilisation(m, r0.response)
    out["r0"]["util"] = {
        k: max(float(np.nanmax(u[f"{a}_{k}_util"].to_numpy())) for a in ("Y", "Z", "A")) for k in ("v", "a", "j")
    }
    out["r0"]["util_axis"] = {
        k: max(("Y", "Z", "A"), key=lambda a: float(np.nanmax(u[f"{a}_{k}_util"].to_numpy()))) for k in ("v", "a", "j")
    }
    print(f"[{variant}] r0 {r0.mean_abs_um:.3f} µm", flush=True)
    kp0, kf0 = out["r0"]["kp"], out["r0"]["kf"]
    for case, (name, t0v) in THESIS_BEST_T0.items():
        fn = search.oga_a if case[0] == "a" else search.oga_b
        t = time.perf_counter()
        res = fn(m, sp, gains=GAINS[case[1]], initial_kp=kp0, initial_kf=kf0, config=search.OgaConfig(t0=t0v))
        out[case] = {
            "T0": name,
            "mean": res.mean_abs_um,
            "time": time.perf_counter() - t,
            "hold_infeasible": int(res.counts["infeasible_hold_instants"]),
            "decisions": int(res.counts["decisions"]),
        }
        print(
            f"[{variant}] OGA({case}) {name} {res.mean_abs_um:.3f} µm, hold-infeasible {out[case]['hold_infeasible']}",
            flush=True,
        )
    t = time.perf_counter()
    opt = search.optimise(m, sp, gains="both", warm_start=r0)
    out["optimise"] = {"mean": opt.mean_abs_um, "time": time.perf_counter() - t}
    print(f"[{variant}] optimise {opt.mean_abs_um:.3f} µm", flush=True)
    out["kf_max"] = {a: float(kf_max(m, sp, a)[0]) for a in ("Y", "Z", "A")}
    print(f"[{variant}] K^F,max {out['kf_max']}", flush=True)
    cache = ROOT / "benchmarks" / "results" / "friction_variants" / f"{variant}.json"
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(out, indent=1))
    return out


def friction_variants_table(runs: dict[str, dict]) -> list[str]:
    """The side-by-side table of the friction variants with the thesis's values."""
    names = [v for v in VARIANTS if v in runs]
    head = "| quantity | thesis | " + " | ".join(VARIANT_LABEL[v] for v in names) + " |"
    rows = [
        "## Friction variants side by side (issue 21)",
        "",
        "Thesis-like part (samples at 6 ms per column: the headroom column's reference is slower); mean |ε_C| (3.4) in µm, "
        "relative change against the variant's own r0; OGA at the thesis's best T0 (Table 3.9); hold-infeasible = "
        "decisions at which holding the gains already violates a constraint (of the decisions in brackets); "
        "utilisation = worst max |·|/limit of r0 over Y, Z, A (axis in brackets); K^F,max by (2.42)-(2.43) on this part.",
        "",
        head,
        "|---|---|" + "---|" * len(names),
    ]

    def cells(f):
        return " | ".join(f(runs[v]) for v in names)

    rows.append("| setpoints (samples at 6 ms) | 852 | " + cells(lambda r: str(r["samples"])) + " |")
    rows.append("| r0 (best fixed gains) | 14.4 | " + cells(lambda r: f"{r['r0']['mean']:.3f}") + " |")
    rows.append(
        "| r0 gains K^P; K^F (Y, Z, A) | 1.2, 1.8, 1; 0.9, 0.8, 0.9 | "
        + cells(
            lambda r: (
                ", ".join(f"{r['r0']['kp'][a]:g}" for a in "YZA")
                + "; "
                + ", ".join(f"{r['r0']['kf'][a]:g}" for a in "YZA")
            )
        )
        + " |"
    )
    for k, label in (("v", "V"), ("a", "A"), ("j", "J")):
        rows.append(
            f"| r0 worst {label} utilisation | ≤ 1 | "
            + cells(lambda r: f"{r['r0']['util'][k]:.2f} ({r['r0']['util_axis'][k]})")
            + " |"
        )
    for case in THESIS_BEST_T0:
        th = THESIS_3_8[case][int(THESIS_BEST_T0[case][0][2]) - 1]
        rows.append(
            f"| OGA({case}) {THESIS_BEST_T0[case][0]} | {th} ({(th / 14.4 - 1) * 100:+.1f} %) | "
            + cells(
                lambda r: (
                    f"{r[case]['mean']:.3f} ({(r[case]['mean'] / r['r0']['mean'] - 1) * 100:+.1f} %), hold-inf. {r[case]['hold_infeasible']} ({r[case]['decisions']})"
                )
            )
            + " |"
        )
    rows.append(
        "| optimise (both gains, from r0) | — | "
        + cells(lambda r: f"{r['optimise']['mean']:.3f} ({(r['optimise']['mean'] / r['r0']['mean'] - 1) * 100:+.1f} %)")
        + " |"
    )
    for a in "YZA":
        rows.append(
            f"| K^F,max {a} (Table 3.1) | {TABLE_3_1_KF_MAX[a]} | " + cells(lambda r: f"{r['kf_max'][a]:.2f}") + " |"
        )
    rows.append(
        "| time (r0 + 8 OGA + optimise, s) | — | "
        + cells(lambda r: f"{r['r0']['time'] + sum(r[c]['time'] for c in THESIS_BEST_T0) + r['optimise']['time']:.0f}")
        + " |"
    )
    return rows + [""]


def _load() -> str:
    import os

    la = os.getloadavg()
    return f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} on {os.cpu_count() or 0} cores"


def search_template(k_now: float, h: float, n: int, k_l: float):
    """The OGA(a) gain template (2.46)-(2.49), as rust/src/oga.rs builds it."""
    import numpy as np

    l1 = min(max(int(round(k_l * n)), 1), n)
    ts = np.full(l1, 1.5 * np.pi) if l1 == 1 else 0.5 * np.pi + np.pi * np.arange(l1) / (l1 - 1)
    return np.concatenate([-0.5 * h * np.sin(ts) + 0.5 * h + k_now, np.full(n - l1, k_now + h)])


def myopia_note(sp, ref, res) -> str:
    """Why OGA(a4) with K^global,min = 0.5 degrades f1a: per-horizon numbers of (2.24)."""
    import numpy as np

    starts = res.counts["horizon_starts"] + [sp.height]
    e_ref = np.nan_to_num(ref.contour["eps_c"].to_numpy())
    e = np.nan_to_num(res.contour["eps_c"].to_numpy())
    h0 = slice(starts[0] + 1, starts[1] + 1)  # positions x_{k+1}..x_{k+N} of horizon 1
    h1 = slice(starts[1] + 1, starts[2] + 1)
    end = starts[1]
    lag = abs(float(sp["Y"][end] - res.response["Y"][end]))
    lag_ref = abs(float(sp["Y"][end] - ref.response["Y"][end]))
    kg = res.schedule["kg_Y"].to_numpy()
    # The smallest raise of the grid (2.51) on the second horizon, template (2.46)-(2.49) with k_l = 0.3: its Y jerk (2.30).
    from oga_rs.constraints import utilisation

    a, b = starts[1], starts[2]
    lo, hi = res.config["kglobal_ranges"]["Y"]
    delta = (hi - lo) / (res.config["p0"] - 1)  # T0 = 1
    raised = kg.copy()
    raised[a:b] = search_template(kg[a], delta, b - a, res.config["k_l"])
    kgs = {x: res.schedule[f"kg_{x}"].to_numpy() for x in res.config["axes"]}
    kgs["Y"] = raised
    resp = oga_rs.simulate(
        oga_rs.Machine.mikron_ucp710(),
        sp,
        kp=res.config["initial_kp"],
        kf=res.config["initial_kf"],
        kglobal=kgs,
        axes=res.config["axes"],
    )
    j_raise = float(utilisation(oga_rs.Machine.mikron_ucp710(), resp, ["Y"])["Y_j_util"].to_numpy()[a:b].max())
    j_hold = float(utilisation(oga_rs.Machine.mikron_ucp710(), res.response, ["Y"])["Y_j_util"].to_numpy()[a:b].max())
    return (
        f"The K^global,min = 0.5 row (range of Table 4.1) is horizon myopia of the greedy horizon-by-horizon Algorithm 1, not a defect "
        f"of the range or the template: on the first, straight horizon (samples 0-{end}) lowering K^global_Y to {kg[end - 1]:.2f} "
        f"lags the tool {lag:.3f} mm behind its setpoint at sample {end} (f1a: {lag_ref:.4f} mm), so the tool has not yet reached the "
        f"first curve when the horizon ends and the horizon's Σε² (2.24) drops from {(e_ref[h0] ** 2).sum():.3g} (holding) to "
        f"{(e[h0] ** 2).sum():.3g} mm². The second horizon inherits the lag (Σε² {(e[h1] ** 2).sum():.3g} against f1a's "
        f"{(e_ref[h1] ** 2).sum():.3g} mm²), and even the smallest raise of the grid there (+{delta:.3f} by the template) reaches "
        f"{j_raise:.2f} J^max_Y (jerk (2.30)) where holding stays at {j_hold:.2f} J^max_Y, so the constraints keep K^global_Y at "
        f"{kg[b - 1]:.2f} through horizon 2 and the lag is paid on the curves. Table 4.6's K^global,min = 0.9 (the only "
        f"value the thesis ran at 1 ms) bounds the lag the first horizon can build."
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--table-4-7", action="store_true", help="only the Table 4.7 analogue (printed)")
    ap.add_argument(
        "--friction-variants",
        nargs="*",
        choices=VARIANTS,
        default=None,
        help="run these friction variants and tabulate them with the cached runs of the others "
        "(none given: all variants, cached ones not re-run)",
    )
    args = ap.parse_args(argv)
    if args.table_4_7:
        print("\n".join(table_4_7()))
        return 0
    if args.friction_variants is not None:
        import json

        cache = ROOT / "benchmarks" / "results" / "friction_variants"
        runs = {v: friction_variant_rows(v) for v in args.friction_variants}
        for v in VARIANTS:
            f = cache / f"{v}.json"
            if v not in runs and f.exists():
                runs[v] = json.loads(f.read_text())
            elif v not in runs and not args.friction_variants:
                runs[v] = friction_variant_rows(v)
        text = "\n".join(friction_variants_table(runs))
        (ROOT / "benchmarks" / "results" / "friction_variants.md").write_text(
            "# Friction variants on the thesis-like part (generated by benchmarks/thesis_tables.py --friction-variants)\n\n"
            + text
        )
        print(text)
        return 0
    t_start = time.perf_counter()
    m = oga_rs.Machine.mikron_ucp710()
    sp, rep = oga_rs.plan(
        m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yza.cl"), feed=3.0, return_report=True
    )
    out: list[str] = [
        "# Thesis experiments on the thesis-like part (generated by benchmarks/thesis_tables.py)",
        "",
        f"Part `fixtures/parts/thesis_like_yza.cl`: {sp.height} samples at Te = {m.te * 1e3:g} ms (thesis: 852), "
        f"cycle {rep.cycle_time:.2f} s. Machine: bundled Mikron UCP 710 model. Mean |ε_C| (3.4) in µm. {_load()} at the start.",
        "",
    ]
    t0 = time.perf_counter()
    r0 = search.fixed(m, sp) if args.quick else search.best_fixed(m, sp)
    t_r0 = time.perf_counter() - t0
    kp0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kp_")}
    kf0 = {c.split("_")[1]: float(r0.schedule[c][0]) for c in r0.schedule.columns if c.startswith("kf_")}
    out += [
        "## r0 (best fixed gains, Table 3.2)",
        "",
        "| | K^P (Y, Z, A) | K^F (Y, Z, A) | mean abs eps_C | time |",
        "|---|---|---|---|---|",
        "| thesis | 1.2, 1.8, 1 | 0.9, 0.8, 0.9 | 14.4 | ~3 days |",
        f"| oga-rs | {', '.join(f'{kp0[a]:g}' for a in ('Y', 'Z', 'A'))} | {', '.join(f'{kf0[a]:g}' for a in ('Y', 'Z', 'A'))} | {r0.mean_abs_um:.3f} | {t_r0:.1f} s |",
        "",
    ]
    r0_mean = r0.mean_abs_um

    def run(method: str, gains: str, **cfg):
        fn = search.oga_a if method == "a" else search.oga_b
        t = time.perf_counter()
        res = fn(m, sp, gains=gains, initial_kp=kp0, initial_kf=kf0, config=search.OgaConfig(**cfg))
        return res, time.perf_counter() - t

    out += [
        "## Table 3.8 / 3.9 analogue: T0 sweeps",
        "",
        "| case | T0 | thesis | oga-rs | vs r0 | time (s) | hold-infeasible instants |",
        "|---|---|---|---|---|---|---|",
    ]
    best: dict[str, list[tuple[float, str, float]]] = {}
    cases_a = ["a2", "a1", "a3"] if not args.quick else ["a2"]
    cases_b = ["b2", "b1", "b3"] if not args.quick else ["b2"]
    for case in cases_a + cases_b:
        method, g = case[0], GAINS[case[1]]
        sweep = T0_A if method == "a" else T0_B
        for i, (name, t0v) in enumerate(sweep.items()):
            if args.quick and i not in (2, 3):
                continue
            res, dt = run(method, g, t0=t0v)
            best.setdefault(case, []).append((res.mean_abs_um, name, dt))
            out.append(
                f"| OGA({case}) {name} | {t0v:g} | {THESIS_3_8[case][i]} | {res.mean_abs_um:.3f} | "
                f"{(1 - res.mean_abs_um / r0_mean) * 100:+.1f} % | {dt:.2f} | {res.counts['infeasible_hold_instants']} |"
            )
            print(out[-1], flush=True)
    out.append("")
    if not args.quick:
        out += [
            "## Table 4.2 analogue: global gain (a4/b4), K^global range (4.4) with K^global,min = 0.5 (Table 4.1)",
            "",
            "| case | T0 | thesis | oga-rs | vs r0 | time (s) | hold-infeasible instants |",
            "|---|---|---|---|---|---|---|",
        ]
        for case, sweep in (("a4", T0_A), ("b4", T0_B)):
            for i, (name, t0v) in enumerate(sweep.items()):
                res, dt = run(case[0], "global", t0=t0v)
                best.setdefault(case, []).append((res.mean_abs_um, name, dt))
                out.append(
                    f"| OGA({case}) {name} | {t0v:g} | {THESIS_3_8[case][i]} | {res.mean_abs_um:.3f} | "
                    f"{(1 - res.mean_abs_um / r0_mean) * 100:+.1f} % | {dt:.2f} | {res.counts['infeasible_hold_instants']} |"
                )
                print(out[-1], flush=True)
        out.append("")
    out += [
        "## Table 3.9 analogue: best T0 case per method",
        "",
        "| case | thesis best (µm, vs r0 14.4) | oga-rs best (µm) | vs r0 | time (s) | thesis MATLAB time | ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for case, runs in best.items():
        mean, name, dt = min(runs)
        th_mean, th_name = min(zip(THESIS_3_8[case], (T0_A if case[0] == "a" else T0_B).keys()))
        out.append(
            f"| OGA({case}) | {th_mean} ({th_name}, {(1 - th_mean / 14.4) * 100:+.1f} %) | {mean:.3f} ({name}) | "
            f"{(1 - mean / r0_mean) * 100:+.1f} % | {dt:.2f} | {THESIS_TIME_S[case] / 60:.0f} min | {THESIS_TIME_S[case] / dt:,.0f}x |"
        )
    out.append("")
    if not args.quick:
        out += [
            "## Table 3.10 analogue: k_l of OGA(a2) (Ra3)",
            "",
            "| k_l | thesis | oga-rs | vs r0 | time (s) |",
            "|---|---|---|---|---|",
        ]
        for kl in (0.1, 0.3, 0.8, 1.0):
            res, dt = run("a", "kf", t0=0.1, k_l=kl)
            out.append(
                f"| {kl} | {THESIS_3_10.get(kl, '')} | {res.mean_abs_um:.3f} | {(1 - res.mean_abs_um / r0_mean) * 100:+.1f} % | {dt:.2f} |"
            )
        out += [
            "",
            "## Table 3.11 analogue: horizon N of OGA(b1) (Rb2)",
            "",
            "| N | thesis | oga-rs | vs r0 | time (s) |",
            "|---|---|---|---|---|",
        ]
        for n in (5, 25, 50, 100):
            res, dt = run("b", "kp", t0=0.05, horizon=n)
            out.append(
                f"| {n} | {THESIS_3_11[n]} | {res.mean_abs_um:.3f} | {(1 - res.mean_abs_um / r0_mean) * 100:+.1f} % | {dt:.2f} |"
            )
        out.append("")
    if not args.quick:
        out += [
            "## Table 3.12 analogue: weighting factor λ^F",
            "",
            "| case | λ^F | thesis | oga-rs | vs r0 | time (s) |",
            "|---|---|---|---|---|---|",
        ]
        thesis_w = {
            ("a", 0.0): 1.4,
            ("a", 1e-4): 3.0,
            ("a", 1e-3): 5.8,
            ("b", 0.0): 6.3,
            ("b", 1e-4): 4.7,
            ("b", 1e-3): 4.7,
        }
        for method, t0v in (("a", 0.1), ("b", 0.01)):
            for lam in (0.0, 1e-4, 1e-3):
                res, dt = run(method, "kf", t0=t0v, lambda_f=lam)
                out.append(
                    f"| OGA({method}2) | {lam:g} | {thesis_w[(method, lam)]} | {res.mean_abs_um:.3f} | "
                    f"{(1 - res.mean_abs_um / r0_mean) * 100:+.1f} % | {dt:.2f} |"
                )
        out.append("")
        out += table_4_7()
    if not args.quick:
        # Issue 8: the whole-trajectory optimiser next to r0, OGA(a2/a3), OGA(b2/b3) on all three bundled parts.
        from benchmarks.bench_optimise import PARTS as OPT_PARTS
        from benchmarks.bench_optimise import run_part

        out += [
            "## Beyond the thesis: whole-trajectory optimiser (issue 8) on the three bundled parts",
            "",
            "Defaults of `search.optimise` (three stages of equally timed knots, relative rule against the warm "
            "start's worst over +-2 samples); the strict rows compare per sample, the reversal-rule row is the "
            "K^F,max rule of the admissible ranges carried over. "
            "Target: at least 90 % below r0 and below OGA(b3) on the thesis-like part, under 30 s.",
            "",
        ]
        for part in OPT_PARTS:
            # the thesis-like part's r0 is the one above (same setpoints, tool and tilt)
            out += run_part(m, part, "best", r0 if part == "thesis_like_yza" else None)
        # Five moving axes (issue 18): the scalable combination against the exhaustive product.
        from benchmarks.bench_optimise import gap_rows

        out += gap_rows(m)
    out += [
        f"Generated in {time.perf_counter() - t_start:.0f} s; {_load()} at the end (times are wall-clock and noisy when other "
        "processes share the cores).",
        "",
    ]
    dest = ROOT / "benchmarks" / "results" / ("thesis_tables_quick.md" if args.quick else "thesis_tables.md")
    dest.parent.mkdir(exist_ok=True)
    dest.write_text("\n".join(out))
    print(f"wrote {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
