"""The ``oga`` command line.

Exit codes: 0 success, 1 runtime failure, 2 usage error. Errors print one line
plus a hint; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import polars as pl
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from . import __version__, data
from .machine import Machine
from .pipeline import BUNDLED_MACHINES
from .planning import FLIP_MODES, INTERPOLATIONS
from .simulation import simulate, tracking_summary

if TYPE_CHECKING:
    from .pipeline import Job

__all__ = ["main"]

DEMO_SETPOINTS = data.setpoints_path("demo_yza")
DEMO_PART = data.part_path("thesis_like_yza")


#: Values of --format (the reader's format names and aliases).
_PART_FORMATS = ("apt", "cl", "cls", "clsf", "ncl", "aptsource", "gcode", "nc", "ngc", "mpf", "iso", "csv", "parquet")
_FORMAT_HELP = "toolpath format of the part (default: from the extension or the content)"


class UsageError(Exception):
    """Bad command-line input (exit code 2)."""


def _load_machine(path: str | None) -> Machine:
    if path is None:
        return Machine.mikron_ucp710()
    try:
        return Machine.from_toml(data.resolve_machine(path))
    except FileNotFoundError as e:
        raise UsageError(str(e)) from None


def _part_path(spec: str) -> Path:
    """A part-program file or a bundled part name (``oga_rs.data.parts()``)."""
    try:
        return data.resolve_part(spec)
    except FileNotFoundError as e:
        raise UsageError(str(e)) from None


def _read_setpoints(path: Path) -> pl.DataFrame:
    if not path.exists():
        raise UsageError(f"setpoint file not found: {path}")
    if path.suffix == ".parquet":
        return pl.read_parquet(path)
    if path.suffix == ".csv":
        return pl.read_csv(path)
    raise UsageError(f"unsupported setpoint format {path.suffix!r} (use .parquet or .csv)")


def _read_part(part: Path, fmt: str | None, machine: Machine, console: Console, quiet: bool):
    """The toolpath of a part and its reader warnings, shown as one short list."""
    from .io import read_toolpath_with_warnings

    df, notes = read_toolpath_with_warnings(part, fmt, travel=machine)
    _show_warnings(notes, console, quiet)
    return df, notes


def _show_warnings(notes: list[str], console: Console, quiet: bool) -> None:
    if notes and not quiet:
        console.print(f"[yellow]{len(notes)} reader warning(s):[/yellow]", highlight=False)
        for n in notes:
            console.print(f"  - {n}", highlight=False, soft_wrap=True)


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
    for _col, head in [
        ("axis", "axis"),
        ("max_abs_err", "max |e|\nµm|mdeg"),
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


#: The case table's columns: (header when there is room, label of the one-column-per-case layout).
_RESULT_COLUMNS = (
    ("case", "case"),
    ("gains", "gains"),
    ("mean |ε_C|\nµm", "mean |ε_C| µm"),
    ("max |ε_C|\nµm", "max |ε_C| µm"),
    ("vs r0", "vs r0"),
    ("vs\ninitial", "vs initial"),
    ("worst\nV/A/J", "worst V/A/J util"),
    ("worst\nI, ΔI", "worst I, ΔI util"),
    ("hold-\ninfeasible", "hold-infeasible"),
    ("time\ns", "time s"),
)


def _result_cells(r: dict) -> list[str]:
    kin = max(r["v_util"], r["a_util"], r["j_util"])
    cur = max(r["i_util"], r["di_util"])
    style = "red" if kin > 1.0 else "green"
    return [
        r["case"],
        r["gains"],
        f"{r['mean_abs_um']:.3f}",
        f"{r['max_abs_um']:.2f}",
        _vs_r0_cell(r["improvement"]),
        _vs_initial_cell(r.get("vs_initial"), bool(r.get("fallback"))),
        f"[{style}]{kin:.3f}[/{style}]",
        f"{cur:.3f}",
        str(r["hold_infeasible"]),
        f"{r['time_s']:.2f}",
    ]


def _vs_r0_cell(improvement: float | None) -> str:
    """Mean |ε_C| against r0 as a change (−: below r0), the sign of "vs initial" beside it;
    the rows keep the thesis's improvement 1 − ε/ε_r0 (``improvement``)."""
    return "-" if improvement is None else f"{(0.0 - improvement) * 100:+.1f} %"


def _vs_initial_cell(vs: float | None, fallback: bool = False) -> str:
    """Mean |ε_C| against the case's initial gains; red when the search ended worse than it started."""
    from .search import WORSE_RTOL

    if fallback:
        return "[red]worse: initial kept[/red]"
    if vs is None:
        return "-"
    text = f"{vs * 100:+.1f} %"
    return f"[red]{text} worse[/red]" if vs > WORSE_RTOL else text


def _show_search_warnings(notes: list[str], console: Console) -> None:
    """The cases that ended worse than their initial gains (WorseThanInitialWarning), in red."""
    for n in notes:
        console.print(f"[red]worse than its start:[/red] {escape(n)}", highlight=False, soft_wrap=True)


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


class _ResultsTable:
    """The case table: one row per case when it fits the terminal, else one
    column per case (an 80-column terminal shows every name and number whole)."""

    def __init__(self, title: str, rows: list[dict]):
        self.title, self.rows = title, rows

    def wide(self) -> Table:
        table = Table(title=self.title)
        for head, _ in _RESULT_COLUMNS:
            table.add_column(head, justify="right")
        for r in self.rows:
            table.add_row(*_result_cells(r))
        return table

    def tall(self) -> Table:
        cells = [_result_cells(r) for r in self.rows]
        table = Table(title=self.title)
        table.add_column("", justify="left")
        for c in cells:
            table.add_column(c[0], justify="right")
        for i, (_, label) in enumerate(_RESULT_COLUMNS[1:], start=1):
            table.add_row(label, *(c[i] for c in cells))
        return table

    def __rich_console__(self, console, options):
        wide = self.wide()
        natural = console.measure(wide, options=options.update(max_width=10_000)).maximum
        yield wide if natural <= options.max_width else self.tall()


def _results_table(title: str, rows: list[dict]) -> _ResultsTable:
    return _ResultsTable(title, rows)


def demo_job(part: Path, machine: str, feed: float, output: Path, quick: bool, t0: float | str | None = None) -> Job:
    """The job ``oga demo`` runs: r0, OGA(a2), OGA(b3) and the optimiser on one part.

    Parameters
    ----------
    part : path
        The part program.
    machine : str
        ``"mikron_ucp710"`` or a machine TOML path.
    feed : float
        Programmed feed F_prog, m/min.
    output : path
        The result folder (replaced results, report).
    quick : bool
        r0 at Table 3.2's gains instead of the best-fixed-gain search, Table
        3.9's best T0 instead of the sweep (unless ``t0`` says otherwise), and a
        3000-trial budget for the optimiser.
    t0 : float, "sweep" or None
        Variation factor T0 (2.55, unitless) of OGA(a2) and OGA(b3): ``"sweep"``
        runs Table 3.8's five values per method and keeps the best; ``None``:
        ``"sweep"``, or Table 3.9's best T0 with ``quick``.

    Returns
    -------
    Job
        The job, with the defaults of :class:`oga_rs.pipeline.Job` (ball tool
        r = 5 mm, tilt 5 deg, yaw 0 deg, friction on).
    """
    from .pipeline import CaseSpec, Job

    if t0 is None:
        t0 = None if quick else "sweep"
    oga = {} if t0 is None else {"t0": t0}
    cases = [
        CaseSpec("r0", "r0", "fixed"),
        CaseSpec("a2", "a", "kf", dict(oga)),
        CaseSpec("b3", "b", "both", dict(oga)),
        CaseSpec("optimise", "optimise", "both", {"max_evaluations": 3000} if quick else {}),
    ]
    return Job(
        source=None,
        machine=machine,
        part=part,
        feed=feed,
        cases=cases,
        r0_mode="initial" if quick else "search",
        output=output,
        report=True,
        export="none",
        overwrite=True,
    )


def cmd_demo(args: argparse.Namespace, console: Console) -> int:
    from . import search
    from .pipeline import gains_of, run_job

    _load_machine(args.machine)  # a missing machine file is a usage error before anything runs
    part = _part_path(args.part) if args.part else DEMO_PART
    out_dir = Path(args.output)
    job = demo_job(part, args.machine or "mikron_ucp710", args.feed, out_dir, args.quick, args.t0)
    job.part_format = args.format

    def planned(machine, setpoints, report, t_plan):
        if not args.json:
            console.print(
                f"[bold]{machine.name}[/bold], part [bold]{part.name}[/bold]: {setpoints.height} setpoints at "
                f"Te = {machine.te * 1e3:g} ms, cycle {report.cycle_time:.2f} s "
                f"({report.ratio:.2f}x the V/A lower bound), planned in {t_plan:.2f} s"
            )

    search.SHOW_PROGRESS = not (args.json or args.quiet) and console.is_terminal
    out = run_job(job, on_plan=planned, report_optional=True)
    _show_warnings(out["warnings"], console, args.json)
    rows = out["rows"]
    report_path = out["paths"].get("report")
    if args.json:
        print(
            json.dumps(
                {
                    "part": str(part),
                    "warnings": out["warnings"],
                    "search_warnings": out["search_warnings"],
                    "samples": out["samples"],
                    "cases": rows,
                    "output": str(out_dir),
                    "report": report_path,
                }
            )
        )
        return 0
    if "report_skipped" in out["paths"]:
        console.print(f"[yellow]no report:[/yellow] {escape(out['paths']['report_skipped'])}")
    console.print(_results_table("Contour error (3.4) and constraint utilisation (1.0 = at the limit)", rows))
    _show_search_warnings(out["search_warnings"], console)
    r0 = out["results"]["r0"]
    console.print(
        f"r0 gains: K^P = {gains_of(r0, 'kp')}, K^F = {gains_of(r0, 'kf')}; results in {out_dir}/"
        + ("" if report_path is None else f", report {report_path}")
    )
    return 0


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
        from .machine import ALL_AXES

        axes = [a.strip() for a in args.axes.split(",") if a.strip()]
        for a in axes:
            if a not in ALL_AXES:
                raise UsageError(f"unknown axis {a!r} in --axes (expected one of {', '.join(ALL_AXES)})")
        have = [c[3:] for c in res.schedule.columns if c.startswith("kp_")]
        missing = [a for a in axes if a not in have]
        if missing:
            raise UsageError(f"axis {', '.join(missing)} has no gain schedule in {name} (scheduled: {', '.join(have)})")
    if args.output is None:
        text = str(export_gains(res, None, args.format, axes=axes, case=name))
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
    from .job import JobError, default_template, load_job
    from .pipeline import run_job

    if args.print_default:
        sys.stdout.write(default_template())
        return 0
    if not args.job:
        raise UsageError("give a job file (oga run JOB.toml) or --print-default")
    jp = Path(args.job)
    if not jp.exists() and args.job in data.jobs():
        jp = data.job_path(args.job)
    if not jp.exists():
        raise UsageError(f"job file not found: {jp} (bundled jobs: {', '.join(data.jobs())})")
    try:
        job = load_job(jp)
    except JobError as e:
        raise UsageError(str(e)) from None
    if args.output:
        job.output = Path(args.output)
    if args.overwrite:
        job.overwrite = True
    if args.format:
        job.part_format = args.format
    if not job.part.exists():
        raise UsageError(f"{jp}: part program not found: {job.part}")
    if job.machine.lower() not in BUNDLED_MACHINES and not Path(job.machine).exists():
        raise UsageError(f"{jp}: machine file not found: {job.machine}")
    if job.output.exists() and any(job.output.iterdir()) and not job.overwrite:
        raise UsageError(f"{job.output} exists and is not empty; pass --overwrite or set outputs.overwrite = true")
    if args.json:
        out = run_job(job, report_optional=True)
    else:
        with console.status("planning...", spinner="dots") as status:
            out = run_job(job, progress=lambda msg: status.update(f"{msg}..."), report_optional=True)
    # matplotlib is an optional extra: without it the saved results stand (as in `oga demo`)
    notes = [f"no report: {out['paths'].pop('report_skipped')}"] if "report_skipped" in out["paths"] else []
    rows = out["rows"]
    if args.json:
        print(
            json.dumps(
                {
                    "job": str(jp),
                    "part": str(job.part),
                    "warnings": out["warnings"],
                    "search_warnings": out["search_warnings"],
                    "samples": out["samples"],
                    "te": out["te"],
                    "cycle_time_s": out["cycle_time_s"],
                    "cases": rows,
                    "paths": out["paths"],
                    "notes": notes,
                },
                default=float,
            )
        )
        return 0
    _show_warnings(out["warnings"], console, False)
    console.print(
        f"{job.part.name}: {out['samples']} setpoints at Te = {out['te'] * 1e3:g} ms, cycle {out['cycle_time_s']:.2f} s"
    )
    console.print(_results_table("Contour error (3.4) and constraint utilisation (1.0 = at the limit)", rows))
    _show_search_warnings(out["search_warnings"], console)
    console.print(
        f"results in {job.output}/" + (f", report {out['paths']['report']}" if "report" in out["paths"] else "")
    )
    for note in notes:
        console.print(f"[yellow]{escape(note)}[/yellow]")
    return 0


def _source_tree() -> Path | None:
    """The oga-rs checkout holding ``benchmarks/``: the one this package runs from (editable), or the working directory."""
    for root in (Path(__file__).resolve().parents[2], Path.cwd()):
        if (root / "benchmarks" / "__main__.py").is_file() and (root / "Cargo.toml").is_file():
            return root
    return None


def cmd_bench(args: argparse.Namespace, console: Console) -> int:
    """Run every benchmark suite (benchmarks/__main__.py) of the source tree."""
    import subprocess

    root = _source_tree()
    if root is None:
        console.print(
            "error: the benchmarks need the oga-rs source tree: run `oga bench` (or `make bench`) in a checkout",
            highlight=False,
            soft_wrap=True,
        )
        return 2
    return subprocess.call([sys.executable, "-m", "benchmarks"], cwd=root)


def cmd_plan(args: argparse.Namespace, console: Console) -> int:
    from .planning import plan

    machine = _load_machine(args.machine)
    part = _part_path(args.part)
    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    toolpath, part_warnings = _read_part(part, args.format, machine, console, args.json)
    options = {
        k: v
        for k, v in (
            ("interpolation", args.interpolation),
            ("flips", args.flips),
            ("feed_override", args.feed_override),
            ("axis_gate_deg", args.axis_gate_deg),
        )
        if v is not None
    }
    sp, report = plan(machine, toolpath, feed=args.feed, te=args.te, return_report=True, **options)
    sp.write_parquet(out)
    info = {
        "output": str(out),
        "warnings": part_warnings,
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
    axes = tuple(a.strip() for a in args.axes.split(",")) if args.axes else ("Y", "Z", machine.tilt_axis)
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
        if args.format:
            from .batch import validate_settings

            settings = validate_settings({**settings, "format": args.format})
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
        for head in (
            "part",
            "case",
            "samples",
            "mean |ε_C| µm",
            "max |ε_C| µm",
            "vs first",
            "vs initial",
            "time s",
            "status",
        ):
            table.add_column(head, justify="right")
        for r in df.iter_rows(named=True):
            ok = r["status"] == "ok"
            table.add_row(
                r["part"],
                r["case"] or "-",
                "-" if r["samples"] is None else str(r["samples"]),
                f"{r['mean_abs_um']:.3f}" if ok else "-",
                f"{r['max_abs_um']:.2f}" if ok else "-",
                _vs_r0_cell(r["improvement"]),
                _vs_initial_cell(r.get("vs_initial"), bool(r.get("fallback"))),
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


def _pairs(items: list[str] | None, flag: str) -> dict[str, str]:
    out = {}
    for it in items or []:
        key, sep, value = it.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise UsageError(f"{flag} expects NAME=VALUE, got {it!r}")
        out[key.strip()] = value.strip()
    return out


def _delays(spec: str | None) -> list[int] | None:
    if spec is None:
        return None
    try:
        if "-" in spec:
            lo, hi = (int(x) for x in spec.split("-", 1))
            out = list(range(lo, hi + 1))
        else:
            out = [int(x) for x in spec.split(",")]
    except ValueError:
        raise UsageError(f"--delays expects LO-HI or a comma list of integers, got {spec!r}") from None
    if not out or min(out) < 0:
        raise UsageError(f"--delays: dead times are whole velocity-loop periods >= 0, got {spec!r}")
    return out


def cmd_identify(args: argparse.Namespace, console: Console) -> int:
    from .identification import fit_axis
    from .identification_report import fit_summary, write_fit_report, write_machine_file

    machine = _load_machine(args.machine)
    if args.example_traces:
        return _write_example_traces(args, machine, console)
    if not args.step:
        raise UsageError("give at least one --step record (or --example-traces DIR to write simulated ones)")
    if args.output is None:
        raise UsageError("give the identified machine file with -o/--output")
    out = Path(args.output)
    page = None if args.no_report else (Path(args.report) if args.report else out.with_suffix(".html"))
    if page is not None:
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            raise UsageError("the HTML page needs matplotlib: pip install 'oga-rs[plot]', or pass --no-report")
    for target in (out, page) if page is not None else (out,):
        if target.exists() and not args.force:
            raise UsageError(f"{target} exists; pass --force to replace it")
    for f in [*args.step, args.sweep, args.validate, args.kf_setpoints]:
        if f is not None and not Path(f).is_file():
            raise UsageError(f"trace file not found: {f}")
    if args.validate and (args.kp is None or args.kf is None):
        raise UsageError("--validate needs the --kp and --kf the trace was measured with")
    fit = fit_axis(
        [Path(f) for f in args.step],
        Path(args.sweep) if args.sweep else None,
        Path(args.validate) if args.validate else None,
        machine=machine,
        axis=args.axis,
        kp=args.kp,
        kf=args.kf,
        columns=_pairs(args.column, "--column"),
        units=_pairs(args.unit, "--unit"),
        delays=_delays(args.delays),
        kf_setpoints=Path(args.kf_setpoints) if args.kf_setpoints else None,
    )
    write_machine_file(fit, out, force=args.force)
    if page is not None:
        write_fit_report(fit, page, force=args.force)
    summary = fit_summary(fit)
    if args.json:
        print(json.dumps({"output": str(out), "report": None if page is None else str(page), **summary}))
        return 0
    table = Table(title=f"axis {fit.axis} identified ({out})")
    for head in ("value", "base", "identified"):
        table.add_column(head, justify="right")
    for k, v in summary["values"].items():
        b = summary["base_values"][k]
        fmt = (
            (lambda x: "[" + ", ".join(f"{y:.4g}" for y in x) + "]") if isinstance(v, list) else (lambda x: f"{x:.6g}")
        )
        table.add_row(k, fmt(b), fmt(v))
    console.print(table)
    rms = ", ".join(f"{100 * r:.2f} %" for r in fit.loop.velocity_rms)
    console.print(f"step fit: velocity RMS {rms} of the step", highlight=False)
    if fit.friction is not None:
        console.print(
            f"friction fit: RMS {fit.friction.rms:.3g} A over {fit.friction.velocity.size} speeds", highlight=False
        )
    if fit.validation is not None:
        v = fit.validation
        console.print(
            f"validation: tracking-error RMS difference {v.rms_diff:.3g} (measured RMS {v.rms_measured:.3g}; "
            f"base model {v.rms_diff_base:.3g}) µm|mdeg",
            highlight=False,
        )
    console.print(
        f"K^P,max = {fit.kp_max.k_max:.1f} (exact {fit.kp_max.k_exact:.3f}); machine file {out}"
        + ("" if page is None else f", page {page}"),
        highlight=False,
    )
    return 0


def _write_example_traces(args: argparse.Namespace, machine: Machine, console: Console) -> int:
    from .synthetic_traces import measured_traces

    folder = Path(args.example_traces)
    traces = measured_traces(machine, args.axis, noise=args.noise, seed=args.seed)
    files = {f"step_{k}.csv": df for k, df in enumerate(traces["steps"])}
    files["sweep.csv"] = traces["sweep"]
    files["position_loop.csv"] = traces["validation"]
    for name in files:
        if (folder / name).exists() and not args.force:
            raise UsageError(f"{folder / name} exists; pass --force to replace it")
    folder.mkdir(parents=True, exist_ok=True)
    for name, df in files.items():
        df.write_csv(folder / name)
    if args.json:
        print(json.dumps({"folder": str(folder), "files": sorted(files), "kp": traces["kp"], "kf": traces["kf"]}))
    else:
        console.print(
            f"{len(files)} simulated traces of axis {args.axis} ({args.noise * 100:g} % noise, seed {args.seed}) in {folder}; "
            f"the position-loop trace ran at K^P = {traces['kp']:g}, K^F = {traces['kf']:g}",
            highlight=False,
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="oga", description="Variable-gain contouring control (OGA) for 5-axis machine tools."
    )
    p.add_argument("--version", action="version", version=f"oga-rs {__version__}")
    _add_global_options(p, in_subcommand=False)
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="bundled Mikron UCP 710 + thesis-like part: plan, r0, OGA(a2), OGA(b3), optimise")
    d.add_argument("--machine", help="machine TOML or bundled machine name (default: bundled Mikron UCP 710)")
    d.add_argument(
        "--part", help="part program or bundled part name (default: thesis_like_yza; see oga_rs.data.parts())"
    )
    d.add_argument("--format", choices=_PART_FORMATS, help=_FORMAT_HELP)
    d.add_argument("--feed", type=float, default=3.0, help="programmed feed F_prog, m/min (default 3)")
    d.add_argument("-o", "--output", default="oga-report", help="result folder (default ./oga-report)")
    d.add_argument(
        "--quick",
        action="store_true",
        help="use Table 3.2's gains as r0 instead of searching them, and Table 3.9's best T0 instead of the sweep",
    )
    d.add_argument(
        "--t0",
        type=_t0_arg,
        default=None,
        help='variation factor T0 (2.55) of OGA(a2) and OGA(b3): "sweep" (default) runs Table 3.8\'s five values '
        "and keeps the best; a number in (0, 1] runs that one (default with --quick: Table 3.9's best T0)",
    )
    d.set_defaults(func=cmd_demo)

    bb = sub.add_parser("bench", help="run the reproducible benchmark suites -> benchmarks/results/RESULTS.md")
    bb.set_defaults(func=cmd_bench)

    pp = sub.add_parser("plan", help="part program -> axis setpoints (jerk-limited feedrate planning)")
    pp.add_argument("part", help="APT/CL, G-code, CSV or Parquet toolpath, or a bundled part name")
    pp.add_argument("--format", choices=_PART_FORMATS, help=_FORMAT_HELP)
    pp.add_argument("-o", "--output", required=True, help="setpoints .parquet")
    pp.add_argument("--machine")
    pp.add_argument("--feed", type=float, default=3.0, help="F_prog, m/min")
    pp.add_argument("--te", type=float, default=None, help="sampling period, s (default: the machine's Te)")
    pp.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        help="geometry between blocks (default spline; linear: C_L lines, tool axis by slerp)",
    )
    pp.add_argument(
        "--flips",
        choices=FLIP_MODES,
        help="a cut that cannot stay on one tilt branch: error naming the block (default) or retract and reorient",
    )
    pp.add_argument("--feed-override", type=float, default=None, help="factor on every cutting feed (default 1)")
    pp.add_argument(
        "--axis-gate-deg",
        type=float,
        default=None,
        help="largest tool-axis angle from the programmed one on a cut, deg (default 0.5)",
    )
    pp.add_argument("--overwrite", action="store_true")
    pp.set_defaults(func=cmd_plan)

    s = sub.add_parser("simulate", help="simulate axis drives on a setpoint file")
    s.add_argument("setpoints", help="setpoints .parquet or .csv with t and the machine axes (X, Y, Z, A or B, C)")
    s.add_argument("-o", "--output", required=True, help="response .parquet")
    s.add_argument("--machine")
    s.add_argument("--axes", default=None, help="comma-separated axes to simulate (default: Y, Z and the tilt axis)")
    s.add_argument("--kp", nargs="*", metavar="AXIS=VALUE")
    s.add_argument("--kf", nargs="*", metavar="AXIS=VALUE")
    s.add_argument("--kglobal", nargs="*", metavar="AXIS=VALUE")
    s.add_argument("--no-friction", action="store_true")
    s.add_argument("--overwrite", action="store_true")
    s.set_defaults(func=cmd_simulate)

    b = sub.add_parser("batch", help="run a folder of part programs (local processes or Dask)")
    b.add_argument("library", help="folder of part programs (*.cl, *.apt, *.nc, *.gcode, *.mpf, *.csv, *.parquet)")
    b.add_argument(
        "--job",
        help="TOML job file (the job schema of `oga run`, without part): machine, feed, tool, tilt_deg, yaw_deg, cases, [config]",
    )
    b.add_argument(
        "--format",
        choices=_PART_FORMATS,
        help="toolpath format of every part (default: from the extension or the content)",
    )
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
    j.add_argument("job", nargs="?", metavar="JOB.toml", help="job file, or a bundled job name (oga_rs.data.jobs())")
    j.add_argument("--print-default", action="store_true", help="print a commented job template and exit")
    j.add_argument("-o", "--output", help="result folder (overrides outputs.directory)")
    j.add_argument("--format", choices=_PART_FORMATS, help=_FORMAT_HELP)
    j.add_argument("--overwrite", action="store_true", help="replace existing results (overrides outputs.overwrite)")
    j.set_defaults(func=cmd_run)

    ii = sub.add_parser(
        "identify",
        help="fit an axis's drive model to measured traces -> machine TOML + HTML page of the fits",
        description="Velocity-loop steps -> velocity PI, current-loop gain, speed-feedback dead time; a "
        "constant-velocity sweep -> friction law (A.9); a position-loop trace -> validation (Fig 2.3); then "
        "K^P,max (2.39) and the K^P/K^F ranges. Traces are CSV or Parquet with columns t, command, velocity, "
        "current, position, setpoint; units in the header (velocity[m/min]) or by --unit.",
    )
    ii.add_argument("--axis", required=True, choices=("X", "Y", "Z", "A", "C"), help="the axis the traces belong to")
    ii.add_argument("--machine", help="base machine TOML or bundled name (default: bundled Mikron UCP 710)")
    ii.add_argument("--step", action="append", metavar="FILE", help="velocity-loop step record (repeat for several)")
    ii.add_argument("--sweep", metavar="FILE", help="constant-velocity sweep (steady current at several speeds)")
    ii.add_argument("--validate", metavar="FILE", help="position-loop trace with setpoint and position")
    ii.add_argument("--kp", type=float, help="K^P of the --validate trace, m/min/mm (rotary rad/min/mrad)")
    ii.add_argument("--kf", type=float, help="K^F of the --validate trace")
    ii.add_argument(
        "--kf-setpoints",
        metavar="FILE",
        help="setpoints (oga plan output) for K^F,max (2.43); default: the --validate trace's",
    )
    ii.add_argument("--column", action="append", metavar="NAME=HEADER", help="read column NAME from HEADER")
    ii.add_argument("--unit", action="append", metavar="NAME=UNIT", help="unit of column NAME when the header has none")
    ii.add_argument(
        "--delays", help="speed-feedback dead times to try, velocity-loop periods (LO-HI or list; default 0-16)"
    )
    ii.add_argument("-o", "--output", help="identified machine TOML")
    ii.add_argument("--report", help="HTML page of the fits (default: the output with .html)")
    ii.add_argument("--no-report", action="store_true", help="write the machine file only (no HTML page)")
    ii.add_argument("--force", action="store_true", help="replace existing output files")
    ii.add_argument(
        "--example-traces",
        metavar="DIR",
        help="write simulated measured traces of the base machine into DIR (CSV) and exit",
    )
    ii.add_argument(
        "--noise", type=float, default=0.01, help="noise level of --example-traces (fraction, default 0.01)"
    )
    ii.add_argument("--seed", type=int, default=0, help="noise seed of --example-traces")
    ii.set_defaults(func=cmd_identify)
    for sp in sub.choices.values():
        _add_global_options(sp, in_subcommand=True)
    return p


def _add_global_options(parser: argparse.ArgumentParser, *, in_subcommand: bool) -> None:
    """--json/--debug/--quiet, accepted before and after the subcommand.

    After the subcommand the default is SUPPRESS: an option not given there
    leaves the value parsed before the subcommand untouched."""
    default = argparse.SUPPRESS if in_subcommand else False
    parser.add_argument("--json", action="store_true", default=default, help="machine-readable output (JSON on stdout)")
    parser.add_argument("--debug", action="store_true", default=default, help="show tracebacks")
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default,
        help="no progress and no result text (errors and --json output still print)",
    )


def main(argv: list[str] | None = None) -> int:
    """Run the ``oga`` command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``); see ``oga --help``.

    Returns
    -------
    int
        Exit code: 0 success, 1 runtime failure, 2 usage error.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    console = Console(quiet=args.quiet)
    try:
        return int(args.func(args, console))
    except UsageError as e:
        if args.debug:
            raise
        console.quiet = False
        console.print(
            f"[red]error:[/red] {escape(str(e))}\nhint: oga {args.command} --help", highlight=False, soft_wrap=True
        )
        return 2
    except KeyboardInterrupt:
        console.quiet = False
        console.print("[yellow]interrupted[/yellow]")
        return 1
    except (ValueError, OSError, ImportError) as e:
        if args.debug:
            raise
        console.quiet = False
        console.print(
            f"[red]error:[/red] {escape(str(e))}\nhint: run with --debug for the traceback",
            highlight=False,
            soft_wrap=True,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
