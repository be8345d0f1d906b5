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

import numpy as np
import polars as pl
from rich.console import Console
from rich.table import Table

from . import __version__
from .machine import Machine
from .simulation import simulate, tracking_summary

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
DEMO_SETPOINTS = FIXTURES / "setpoints" / "demo_yza.parquet"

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


def cmd_demo(args: argparse.Namespace, console: Console) -> int:
    machine = _load_machine(args.machine)
    setpoints = _read_setpoints(Path(args.setpoints) if args.setpoints else DEMO_SETPOINTS)
    axes = ("Y", "Z", "A")
    t0 = time.perf_counter()
    response = simulate(machine, setpoints, kp=BEST_FIXED_KP, kf=BEST_FIXED_KF, axes=axes)
    elapsed = time.perf_counter() - t0
    summary = tracking_summary(machine, response, axes)
    if args.json:
        print(json.dumps({"samples": setpoints.height, "seconds": elapsed, "axes": summary.to_dicts()}))
        return 0
    console.print(f"[bold]{machine.name}[/bold]: {setpoints.height} setpoints at Te = {machine.te * 1e3:g} ms, "
                  f"best fixed gains of Table 3.2 (K^P = {BEST_FIXED_KP}, K^F = {BEST_FIXED_KF})")
    console.print(_summary_table("Tracking errors and constraint utilisation (1.0 = at the limit)", summary))
    console.print(f"simulated {len(axes)} axes with all inner loops in {elapsed * 1e3:.1f} ms")
    return 0


def cmd_simulate(args: argparse.Namespace, console: Console) -> int:
    machine = _load_machine(args.machine)
    setpoints = _read_setpoints(Path(args.setpoints))
    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    axes = tuple(a.strip() for a in args.axes.split(","))
    response = simulate(machine, setpoints, kp=_parse_gains(args.kp, "kp"), kf=_parse_gains(args.kf, "kf"),
                        kglobal=_parse_gains(args.kglobal, "kglobal"), axes=axes, friction=not args.no_friction)
    response.write_parquet(out)
    summary = tracking_summary(machine, response, axes)
    if args.json:
        print(json.dumps({"output": str(out), "axes": summary.to_dicts()}))
    else:
        console.print(_summary_table(f"{out}", summary))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="oga", description="Variable-gain contouring control (OGA) for 5-axis machine tools.")
    p.add_argument("--version", action="version", version=f"oga-rs {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="simulate the bundled Mikron UCP 710 on the bundled setpoints")
    d.add_argument("--machine", help="machine TOML (default: bundled Mikron UCP 710)")
    d.add_argument("--setpoints", help="setpoints .parquet/.csv (default: bundled)")
    d.set_defaults(func=cmd_demo)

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
        console.print(f"[red]error:[/red] {e}\nhint: oga {args.command} --help", highlight=False)
        return 2
    except KeyboardInterrupt:
        console.print("[yellow]interrupted[/yellow]")
        return 1
    except (ValueError, OSError) as e:
        if args.debug:
            raise
        console.print(f"[red]error:[/red] {e}\nhint: run with --debug for the traceback", highlight=False)
        return 1


if __name__ == "__main__":
    sys.exit(main())
