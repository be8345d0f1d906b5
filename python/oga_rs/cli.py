"""The ``oga`` command line.

Exit codes: 0 success, 1 runtime failure, 2 usage error. Errors print one line
plus a hint; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import polars as pl
from rich.console import Console
from rich.table import Table

from . import __version__
from .machine import Machine
from .simulation import simulate, tracking_summary

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
DEMO_SETPOINTS = FIXTURES / "setpoints" / "demo_yza.parquet"
DEMO_PART = FIXTURES / "parts" / "thesis_like_yza.cl"

# Best fixed gains of Table 3.2 (thesis part): the reference case r0.
BEST_FIXED_KP = {"Y": 1.2, "Z": 1.8, "A": 1.0}
BEST_FIXED_KF = {"Y": 0.9, "Z": 0.8, "A": 0.9}


class UsageError(Exception):
    """Bad command-line input (exit code 2)."""


def _load_machine(path: str | None) -> Machine:
    if path is None:
        return Machine.mikron_ucp710()
    p = Path(path)
    if not p.exists():
        raise UsageError(f"machine file not found: {p}")
    return Machine.from_toml(p)


def _read_setpoints(path: Path) -> pl.DataFrame:
    if not path.exists():
        raise UsageError(f"setpoint file not found: {path}")
    if path.suffix == ".parquet":
        return pl.read_parquet(path)
    if path.suffix == ".csv":
        return pl.read_csv(path)
    raise UsageError(f"unsupported setpoint format {path.suffix!r} (use .parquet or .csv)")


def _parse_gains(items: list[str] | None, name: str) -> dict[str, float] | None:
    if not items:
        return None
    out = {}
    for it in items:
        axis, sep, value = it.partition("=")
        if not sep:
            raise UsageError(f"--{name} expects AXIS=VALUE, got {it!r}")
        try:
            out[axis.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--{name} {it!r}: {value!r} is not a number") from None
    return out


def _summary_table(title: str, summary: pl.DataFrame) -> Table:
    table = Table(title=title)
    for col, head in [
        ("axis", "axis"),
        ("max_abs_err", "max |e| (µm|mdeg)"),
        ("rms_err", "RMS e"),
        ("v_util", "V/Vmax"),
        ("a_util", "A/Amax"),
        ("j_util", "J/Jmax"),
        ("i_util", "I/Imax"),
        ("di_util", "ΔI/ΔImax"),
    ]:
        table.add_column(head, justify="right")
    for row in summary.iter_rows(named=True):
        cells = [row["axis"]]
        for key in ("max_abs_err", "rms_err"):
            cells.append(f"{row[key]:.2f}")
        for key in ("v_util", "a_util", "j_util", "i_util", "di_util"):
            v = row[key]
            style = "red" if v > 1.0 else ("yellow" if v > 0.9 else "green")
            cells.append(f"[{style}]{v:.3f}[/{style}]")
        table.add_row(*cells)
    return table


def _results_table(title: str, rows: list[dict]) -> Table:
    table = Table(title=title)
    for head in (
        "case",
        "gains",
        "mean |ε_C| µm",
        "max |ε_C| µm",
        "vs r0",
        "vs initial",
        "worst V/A/J util",
        "worst I, ΔI util",
        "hold-infeasible",
        "time s",
    ):
        table.add_column(head, justify="right")
    for r in rows:
        kin = max(r["v_util"], r["a_util"], r["j_util"])
        cur = max(r["i_util"], r["di_util"])
        style = "red" if kin > 1.0 else "green"
        table.add_row(
            r["case"],
            r["gains"],
            f"{r['mean_abs_um']:.3f}",
            f"{r['max_abs_um']:.2f}",
            "-" if r["improvement"] is None else f"{r['improvement'] * 100:+.1f} %",
            _vs_initial_cell(r.get("vs_initial")),
            f"[{style}]{kin:.3f}[/{style}]",
            f"{cur:.3f}",
            str(r["hold_infeasible"]),
            f"{r['time_s']:.2f}",
        )
    return table


def _vs_initial_cell(vs: float | None) -> str:
    """Mean |ε_C| against the initial gains; red when the search ended worse than it started."""
    from .search import WORSE_RTOL

    if vs is None:
        return "-"
    text = f"{vs * 100:+.1f} %"
    return f"[red]{text} worse[/red]" if vs > WORSE_RTOL else text


def _row(case: str, res, r0_mean: float | None) -> dict:
    util = res.utilisation
    return {
        "case": case,
        "gains": res.gains,
        "mean_abs_um": res.mean_abs_um,
        "max_abs_um": float(res.metrics["max_abs_um"]),
        "improvement": None if r0_mean is None else 1.0 - res.mean_abs_um / r0_mean,
        "v_util": float(util["v_util"].max()),
        "a_util": float(util["a_util"].max()),
        "j_util": float(util["j_util"].max()),
        "i_util": float(util["i_util"].max()),
        "di_util": float(util["di_util"].max()),
        "hold_infeasible": int(res.counts.get("infeasible_hold_instants", 0)),
        "vs_initial": res.vs_initial,
        "fallback": bool(res.counts.get("fallback", False)),
        "time_s": res.wall_time_s,
    }


def _t0_arg(text: str) -> str | float:
    """``--t0``: "sweep" or a number in (0, 1]."""
    if text == "sweep":
        return text
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected "sweep" or a number in (0, 1], got {text!r}') from None
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"T0 must lie in (0, 1] (2.55), got {text}")
    return v


def cmd_demo(args: argparse.Namespace, console: Console) -> int:
    from . import search
    from .io import read_toolpath
    from .planning import plan

    machine = _load_machine(args.machine)
    part = Path(args.part) if args.part else DEMO_PART
    if not part.exists():
        raise UsageError(f"part program not found: {part}")
    out_dir = Path(args.output)
    t0 = time.perf_counter()
    setpoints, report = plan(machine, read_toolpath(part), feed=args.feed, return_report=True)
    t_plan = time.perf_counter() - t0
    if not args.json:
        console.print(
            f"[bold]{machine.name}[/bold], part [bold]{part.name}[/bold]: {setpoints.height} setpoints at "
            f"Te = {machine.te * 1e3:g} ms, cycle {report.cycle_time:.2f} s "
            f"({report.ratio:.2f}x the V/A lower bound), planned in {t_plan:.2f} s"
        )
    cases = []
    search.SHOW_PROGRESS = not args.json and console.is_terminal
    r0 = search.best_fixed(machine, setpoints) if not args.quick else search.fixed(machine, setpoints)
    cases.append(("r0", r0))
    t0_cfg = search.OgaConfig(t0=getattr(args, "t0", "sweep"))
    a2 = search.oga_a(
        machine, setpoints, gains="kf", initial_kp=_gains_of(r0, "kp"), initial_kf=_gains_of(r0, "kf"), config=t0_cfg
    )
    cases.append(("OGA(a2)", a2))
    b3 = search.oga_b(
        machine, setpoints, gains="both", initial_kp=_gains_of(r0, "kp"), initial_kf=_gains_of(r0, "kf"), config=t0_cfg
    )
    cases.append(("OGA(b3)", b3))
    # Beyond the thesis (issue 8): the whole-trajectory optimiser from r0; a
    # small trial budget in --quick mode.
    opt = search.optimise(
        machine, setpoints, gains="both", warm_start=r0, **({"max_evaluations": 3000} if args.quick else {})
    )
    cases.append(("optimise", opt))
    rows = [_row(name, res, None if name == "r0" else r0.mean_abs_um) for name, res in cases]
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, res in cases:
        res.save(out_dir / name.replace("(", "_").replace(")", ""), overwrite=True)
    pl.DataFrame(rows).write_parquet(out_dir / "summary.parquet")
    report_path = _demo_report(dict(cases), out_dir, machine, console, args.json)
    if args.json:
        print(
            json.dumps(
                {
                    "part": str(part),
                    "samples": setpoints.height,
                    "cases": rows,
                    "output": str(out_dir),
                    "report": None if report_path is None else str(report_path),
                }
            )
        )
        return 0
    console.print(_results_table("Contour error (3.4) and constraint utilisation (1.0 = at the limit)", rows))
    console.print(
        f"r0 gains: K^P = {_gains_of(r0, 'kp')}, K^F = {_gains_of(r0, 'kf')}; results in {out_dir}/"
        + ("" if report_path is None else f", report {report_path}")
    )
    return 0


def _demo_report(cases: dict, out_dir: Path, machine: Machine, console: Console, quiet: bool) -> Path | None:
    """The demo's HTML report; skipped with a note when matplotlib is missing."""
    try:
        from .report import write_report

        with console.status("report...", spinner="dots") if not quiet else _nullcontext():
            return write_report(cases, out_dir, machine, overwrite=True)
    except ImportError as e:
        if not quiet:
            console.print(f"[yellow]no report:[/yellow] {e}")
        return None


# ------------------------------------------------------------ report / export / run
def _result_path(path: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise UsageError(f"result not found: {p}")
    return p


def cmd_report(args: argparse.Namespace, console: Console) -> int:
    from .report import load_results, write_report

    paths = [_result_path(r) for r in args.results]
    try:
        cases = load_results(paths if len(paths) > 1 else paths[0])
    except ValueError as e:
        raise UsageError(str(e)) from None
    machine = _load_machine(args.machine)
    out = (
        Path(args.output)
        if args.output
        else (paths[0] if len(paths) == 1 and paths[0].is_dir() else Path("oga-report"))
    )
    index = write_report(cases, out, machine, overwrite=args.overwrite)
    figures = sorted(str(f) for f in out.glob("fig*.png"))
    if args.json:
        print(json.dumps({"report": str(index), "cases": list(cases), "figures": figures}))
    else:
        console.print(f"report of {', '.join(cases)}: {index} ({len(figures)} figures)")
    return 0


def cmd_export(args: argparse.Namespace, console: Console) -> int:
    from .export import export_gains
    from .report import load_results

    p = _result_path(args.result)
    try:
        cases = load_results(p)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if len(cases) != 1:
        if not args.case:
            raise UsageError(f"{p} holds {len(cases)} results ({', '.join(cases)}); pick one with --case")
        if args.case not in cases:
            raise UsageError(f"no case {args.case!r} in {p} (cases: {', '.join(cases)})")
        name, res = args.case, cases[args.case]
    else:
        name, res = next(iter(cases.items()))
    axes = None
    if args.axes:
        from .machine import AXES

        axes = [a.strip() for a in args.axes.split(",") if a.strip()]
        for a in axes:
            if a not in AXES:
                raise UsageError(f"unknown axis {a!r} in --axes (expected one of {', '.join(AXES)})")
        have = [c[3:] for c in res.schedule.columns if c.startswith("kp_")]
        missing = [a for a in axes if a not in have]
        if missing:
            raise UsageError(f"axis {', '.join(missing)} has no gain schedule in {name} (scheduled: {', '.join(have)})")
    if args.output is None:
        text = export_gains(res, None, args.format, axes=axes, case=name)
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        return 0
    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    export_gains(res, out, args.format, axes=axes, overwrite=args.overwrite, case=name)
    n = res.schedule.height
    if args.json:
        print(json.dumps({"output": str(out), "case": name, "format": args.format, "samples": n}))
    else:
        console.print(f"{out}: gain schedule of {name}, {n} samples ({args.format})")
    return 0


def cmd_run(args: argparse.Namespace, console: Console) -> int:
    from .job import JobError, default_template, load_job, run_job

    if args.print_default:
        sys.stdout.write(default_template())
        return 0
    if not args.job:
        raise UsageError("give a job file (oga run JOB.toml) or --print-default")
    jp = Path(args.job)
    if not jp.exists():
        raise UsageError(f"job file not found: {jp}")
    try:
        job = load_job(jp)
    except JobError as e:
        raise UsageError(str(e)) from None
    if args.output:
        job.output = Path(args.output)
    if args.overwrite:
        job.overwrite = True
    if not job.part.exists():
        raise UsageError(f"{jp}: part program not found: {job.part}")
    if job.machine not in ("mikron_ucp710", "mikron") and not Path(job.machine).exists():
        raise UsageError(f"{jp}: machine file not found: {job.machine}")
    if job.output.exists() and any(job.output.iterdir()) and not job.overwrite:
        raise UsageError(f"{job.output} exists and is not empty; pass --overwrite or set outputs.overwrite = true")
    if args.json:
        out = run_job(job)
    else:
        with console.status("planning...", spinner="dots") as status:
            out = run_job(job, progress=lambda msg: status.update(f"{msg}..."))
    rows = out["rows"]
    if args.json:
        print(
            json.dumps(
                {
                    "job": str(jp),
                    "part": str(job.part),
                    "samples": out["samples"],
                    "te": out["te"],
                    "cycle_time_s": out["cycle_time_s"],
                    "cases": rows,
                    "paths": out["paths"],
                },
                default=float,
            )
        )
        return 0
    console.print(
        f"{job.part.name}: {out['samples']} setpoints at Te = {out['te'] * 1e3:g} ms, cycle {out['cycle_time_s']:.2f} s"
    )
    console.print(_results_table("Contour error (3.4) and constraint utilisation (1.0 = at the limit)", rows))
    console.print(
        f"results in {job.output}/" + (f", report {out['paths']['report']}" if "report" in out["paths"] else "")
    )
    return 0


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _gains_of(res, kind: str) -> dict[str, float]:
    return {c.split("_")[1]: float(res.schedule[c][0]) for c in res.schedule.columns if c.startswith(f"{kind}_")}


def cmd_bench(args: argparse.Namespace, console: Console) -> int:
    """Run every benchmark suite (benchmarks/__main__.py) of the source tree."""
    import subprocess

    root = FIXTURES.parent
    if not (root / "benchmarks" / "__main__.py").exists():
        raise UsageError(
            "the benchmarks live in the oga-rs source tree; run `oga bench` from an editable install of it"
        )
    return subprocess.call([sys.executable, "-m", "benchmarks"], cwd=root)


def cmd_plan(args: argparse.Namespace, console: Console) -> int:
    from .io import read_toolpath
    from .planning import plan

    machine = _load_machine(args.machine)
    part = Path(args.part)
    if not part.exists():
        raise UsageError(f"part program not found: {part}")
    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    sp, report = plan(machine, read_toolpath(part), feed=args.feed, te=args.te, return_report=True)
    sp.write_parquet(out)
    info = {
        "output": str(out),
        "samples": report.n_samples,
        "te": report.te,
        "cycle_time": report.cycle_time,
        "lower_bound_time": report.lower_bound_time,
        "ratio": report.ratio,
    }
    if args.json:
        print(json.dumps(info))
    else:
        console.print(
            f"{out}: {report.n_samples} samples at Te = {report.te * 1e3:g} ms, cycle {report.cycle_time:.3f} s "
            f"(V/A lower bound {report.lower_bound_time:.3f} s, ratio {report.ratio:.2f})"
        )
        console.print(report.utilisation)
    return 0


def cmd_simulate(args: argparse.Namespace, console: Console) -> int:
    machine = _load_machine(args.machine)
    setpoints = _read_setpoints(Path(args.setpoints))
    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    axes = tuple(a.strip() for a in args.axes.split(","))
    response = simulate(
        machine,
        setpoints,
        kp=_parse_gains(args.kp, "kp"),
        kf=_parse_gains(args.kf, "kf"),
        kglobal=_parse_gains(args.kglobal, "kglobal"),
        axes=axes,
        friction=not args.no_friction,
    )
    response.write_parquet(out)
    summary = tracking_summary(machine, response, axes)
    if args.json:
        print(json.dumps({"output": str(out), "axes": summary.to_dicts()}))
    else:
        console.print(_summary_table(f"{out}", summary))
    return 0


def cmd_batch(args: argparse.Namespace, console: Console) -> int:
    from .batch import BatchInterrupted, last_run_counts, load_settings, run_batch

    lib = Path(args.library)
    if not lib.is_dir():
        raise UsageError(f"library folder not found: {lib}")
    if args.job is not None and not Path(args.job).is_file():
        raise UsageError(f"job file not found: {args.job}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.scheduler is not None and args.engine != "dask":
        raise UsageError("--scheduler needs --engine dask")
    try:
        settings = load_settings(args.job)
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = Path(args.output)
    try:
        df = run_batch(
            lib,
            settings,
            out_dir=out,
            engine=args.engine,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=not args.json,
        )
    except RuntimeError as e:  # e.g. dask.distributed missing, scheduler unreachable
        console.print(f"[red]error:[/red] {e}", highlight=False)
        return 1
    except BatchInterrupted as e:
        console.print(
            f"[yellow]interrupted[/yellow]: {e.table['part'].n_unique()} part(s) finished, "
            f"table in {out / 'batch_results.parquet'}; re-run to resume"
        )
        return 1
    counts = last_run_counts()
    failed = df.filter(pl.col("status") != "ok")
    if args.json:
        print(json.dumps({"output": str(out / "batch_results.parquet"), **counts, "rows": df.to_dicts()}))
    else:
        table = Table(title=f"batch {lib} ({counts['parts']} parts, {counts['skipped']} skipped as done)")
        for head in ("part", "case", "samples", "mean |ε_C| µm", "max |ε_C| µm", "vs first", "time s", "status"):
            table.add_column(head, justify="right")
        for r in df.iter_rows(named=True):
            ok = r["status"] == "ok"
            table.add_row(
                r["part"],
                r["case"] or "-",
                "-" if r["samples"] is None else str(r["samples"]),
                f"{r['mean_abs_um']:.3f}" if ok else "-",
                f"{r['max_abs_um']:.2f}" if ok else "-",
                "-" if r["improvement"] is None else f"{r['improvement'] * 100:+.1f} %",
                _vs_initial_cell(r.get("vs_initial")),
                f"{r['time_s']:.2f}",
                "[green]ok[/green]" if ok else f"[red]error[/red] {r['error']}",
            )
        console.print(table)
        console.print(f"results: {out / 'batch_results.parquet'}")
    if failed.height:
        if not args.json:
            console.print(f"[red]{failed.height} part(s) failed[/red] (status error in the table)", highlight=False)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="oga", description="Variable-gain contouring control (OGA) for 5-axis machine tools."
    )
    p.add_argument("--version", action="version", version=f"oga-rs {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="bundled Mikron UCP 710 + thesis-like part: plan, r0, OGA(a2), OGA(b3), optimise")
    d.add_argument("--machine", help="machine TOML (default: bundled Mikron UCP 710)")
    d.add_argument("--part", help="part program (default: fixtures/parts/thesis_like_yza.cl)")
    d.add_argument("--feed", type=float, default=3.0, help="programmed feed F_prog, m/min (default 3)")
    d.add_argument("-o", "--output", default="oga-report", help="result folder (default ./oga-report)")
    d.add_argument("--quick", action="store_true", help="use Table 3.2's gains as r0 instead of searching them")
    d.add_argument(
        "--t0",
        type=_t0_arg,
        default="sweep",
        help='variation factor T0 (2.55) of OGA(a2) and OGA(b3): "sweep" (default) runs Table 3.8\'s five values '
        "and keeps the best; a number in (0, 1] runs that one",
    )
    d.set_defaults(func=cmd_demo)

    bb = sub.add_parser("bench", help="run the reproducible benchmark suites -> benchmarks/results/RESULTS.md")
    bb.set_defaults(func=cmd_bench)

    pp = sub.add_parser("plan", help="part program -> axis setpoints (jerk-limited feedrate planning)")
    pp.add_argument("part", help="APT/CL, G-code, CSV or Parquet toolpath")
    pp.add_argument("-o", "--output", required=True, help="setpoints .parquet")
    pp.add_argument("--machine")
    pp.add_argument("--feed", type=float, default=3.0, help="F_prog, m/min")
    pp.add_argument("--te", type=float, default=None, help="sampling period, s (default: the machine's Te)")
    pp.add_argument("--overwrite", action="store_true")
    pp.set_defaults(func=cmd_plan)

    s = sub.add_parser("simulate", help="simulate axis drives on a setpoint file")
    s.add_argument("setpoints", help="setpoints .parquet or .csv with t, X, Y, Z, A, C")
    s.add_argument("-o", "--output", required=True, help="response .parquet")
    s.add_argument("--machine")
    s.add_argument("--axes", default="Y,Z,A")
    s.add_argument("--kp", nargs="*", metavar="AXIS=VALUE")
    s.add_argument("--kf", nargs="*", metavar="AXIS=VALUE")
    s.add_argument("--kglobal", nargs="*", metavar="AXIS=VALUE")
    s.add_argument("--no-friction", action="store_true")
    s.add_argument("--overwrite", action="store_true")
    s.set_defaults(func=cmd_simulate)

    b = sub.add_parser("batch", help="run a folder of part programs (local processes or Dask)")
    b.add_argument("library", help="folder of part programs (*.cl, *.apt, *.nc, *.gcode, *.mpf, *.csv, *.parquet)")
    b.add_argument("--job", help="TOML job file: machine, feed, tool, tilt, yaw, cases, [config]")
    b.add_argument("--engine", choices=("local", "dask"), default="local")
    b.add_argument("--scheduler", help="dask scheduler address (default: a LocalCluster)")
    b.add_argument("--workers", type=int, default=None, help="processes / LocalCluster workers")
    b.add_argument("-o", "--output", default="oga-batch", help="result folder (default ./oga-batch)")
    b.set_defaults(func=cmd_batch)
    r = sub.add_parser("report", help="HTML report + PNG figures of saved results")
    r.add_argument(
        "results",
        nargs="+",
        metavar="RESULT",
        help="saved result folder(s), or a folder of results (oga demo / oga run output)",
    )
    r.add_argument("-o", "--output", help="report folder (default: the RESULT folder when one is given)")
    r.add_argument("--machine", help="machine TOML for limits and identification (default: bundled Mikron UCP 710)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing report")
    r.set_defaults(func=cmd_report)

    e = sub.add_parser("export", help="per-sample gain table (one row per position-loop sample) for a CNC")
    e.add_argument("result", metavar="RESULT", help="saved result folder (or a folder of results with --case)")
    e.add_argument("--format", choices=("csv", "json"), default="csv")
    e.add_argument("-o", "--output", help="output file (default: standard output)")
    e.add_argument("--case", help="case name when RESULT holds several results")
    e.add_argument("--axes", help="comma-separated axes to export (default: all scheduled axes)")
    e.add_argument("--overwrite", action="store_true")
    e.set_defaults(func=cmd_export)

    j = sub.add_parser("run", help="run a job file: plan, cases, results, report, export")
    j.add_argument("job", nargs="?", metavar="JOB.toml")
    j.add_argument("--print-default", action="store_true", help="print a commented job template and exit")
    j.add_argument("-o", "--output", help="result folder (overrides outputs.directory)")
    j.add_argument("--overwrite", action="store_true", help="replace existing results (overrides outputs.overwrite)")
    j.set_defaults(func=cmd_run)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    console = Console()
    try:
        return int(args.func(args, console))
    except UsageError as e:
        if args.debug:
            raise
        console.print(f"[red]error:[/red] {e}\nhint: oga {args.command} --help", highlight=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        console.print("[yellow]interrupted[/yellow]")
        return 1
    except (ValueError, OSError, ImportError) as e:
        if args.debug:
            raise
        console.print(
            f"[red]error:[/red] {e}\nhint: run with --debug for the traceback", highlight=False, soft_wrap=True
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
