"""Job files for ``oga run``: everything an OGA-GUI session held (thesis Ch.4 §4), in TOML.

A job names the machine, the part program, the feed and sampling period, the
tool and its orientation (tilt/yaw), the controller, the cases to run
(``r0``, ``a1``..``a4``, ``b1``..``b4``) with per-case search settings, the
constraint toggles and the outputs. :func:`default_template` is a commented
template (``oga run --print-default``); :func:`load_job` parses and validates
a file (unknown keys are errors naming the key); :func:`run_job` runs the
pipeline plan → cases → saved results → optional report and export.

Relative ``machine`` and ``part`` paths are read relative to the job file's
folder, then the working directory, then the oga-rs source tree (for the
bundled ``fixtures/``); ``outputs.directory`` is relative to the
working directory.
"""

from __future__ import annotations

import re
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .machine import AXES

__all__ = ["CASE_GAINS", "CaseSpec", "Job", "JobError", "default_template", "load_job", "parse_job", "run_job"]

#: Case number → the ``gains`` argument of :func:`oga_rs.search.oga_a` / ``oga_b``.
CASE_GAINS = {"1": "kp", "2": "kf", "3": "both", "4": "global"}
CONTROLLERS = ("p+ffw", "gpc")
#: The source tree holding the bundled ``fixtures/`` (last fallback for relative paths).
_REPO = Path(__file__).resolve().parents[2]
TOOL_KINDS = ("ball", "toric", "flat")
EXPORT_FORMATS = ("csv", "json", "none")
CASE_KEYS = {
    "p0",
    "t0",
    "horizon",
    "k_l",
    "c0",
    "lambda_p",
    "lambda_f",
    "fixed_axes",
    "initial_kp",
    "initial_kf",
    "kglobal_min",
    "fallback",
    "combination",
}
GPC_KEYS = {"lambda", "n1", "n2", "nu", "c_factors", "a", "b"}
#: K^global,min of Table 4.6 (the GPC experiment at Te = 1 ms): the default lower bound of a4/b4 with controller "gpc".
GPC_KGLOBAL_MIN = 0.9


class JobError(ValueError):
    """An invalid job file: the message names the file and the offending key."""


DEFAULT_TEMPLATE = """\
# oga-rs job file (oga run JOB.toml). Every key is optional unless marked required.
# Units: feed m/min, te s, lengths mm, angles deg, K^P m/min/mm (rotary rad/min/mrad).

# Machine: "mikron_ucp710" (bundled) or a path to a machine TOML.
machine = "mikron_ucp710"
# Part program (required): APT/CL, G-code, CSV or Parquet tool path.
# Relative paths are read from the job file's folder, then the working directory, then the oga-rs source tree.
part = "fixtures/parts/thesis_like_yza.cl"
# Programmed feed F_prog, m/min.
feed = 3.0
# Position-loop sampling period Te, s (0 or absent: the machine's Te).
te = 0.0
# Tool orientation used for the contact points (Fig 1.3), deg.
tilt_deg = 5.0
yaw_deg = 0.0
# Controller: "p+ffw" (the thesis's P + feed-forward) or "gpc" (the RST controller of Ch.4 §3,
# designed from the [gpc] table; only r0 = the GPC at K^global = 1, a4 and b4 exist then).
controller = "p+ffw"

[tool]
kind = "ball"        # "ball", "toric" or "flat"
R = 5.0              # outer radius, mm
r = 5.0              # corner radius, mm (ball: r = R)

[gains]
# Axes to simulate and tune (empty: the moving axes of the setpoints).
axes = []
# Axes that keep their initial gains in every OGA case.
fixed_axes = []
# Initial gains (2.45) per axis; absent axes take Table 3.2's best fixed gains.
# With from_r0 = true the OGA cases start from r0's gains instead (as `oga demo`).
initial_kp = { Y = 1.2, Z = 1.8, A = 1.0 }
initial_kf = { Y = 0.9, Z = 0.8, A = 0.9 }
from_r0 = true

[cases]
# Cases to run, in order: r0 (reference), a1..a4 = OGA(a), b1..b4 = OGA(b);
# 1 = K^P, 2 = K^F, 3 = both, 4 = K^global.
run = ["r0", "a2", "b3"]
# r0: "search" finds the best fixed gains (Ch.3 §1.3); "initial" evaluates the initial gains.
r0 = "search"

# Per-case overrides of the OgaConfig defaults (Table 3.4), e.g.:
[cases.a2]
p0 = 10              # potential values per gain (2.53)
t0 = "sweep"         # variation factor T0 (2.55): "sweep" runs Table 3.8's five values and keeps
                     # the best; a number (e.g. 0.1) runs that one; absent: Table 3.9's best
# fallback = false   # true: a search that ends worse than its initial gains returns them
# combination = "auto"  # "exhaustive" | "descent": how the axes' candidates are combined
k_l = 0.3            # sinusoidal part of the template (2.48)
# c0 = 0.02          # Algorithm 1's linear-portion curvature bound, 1/mm
# lambda_p = 0.0     # weights of (2.24)
# lambda_f = 0.0
# fixed_axes = ["A"]
# initial_kp = { Y = 1.0 }

[cases.b3]
p0 = 5
t0 = "sweep"
horizon = 25         # receding horizon N, samples

# With controller = "gpc" (defaults: model (4.10), identified at te = 0.001, and Table 4.5):
# [gpc]
# lambda = { Y = 0.0002, Z = 0.001 }   # λ per axis (4.7); Table 4.5 gives Y and Z
# n1 = 1
# n2 = 12
# nu = 1
# c_factors = [[1.0, -1.0], [1.0, -0.8], [1.0, -0.9]]   # C(q^-1) as a product of factors
# a = [1.0, -2.729, 2.444, -0.6697, -0.04502]  # model A y = B u(t-1) for another Te (used as given)
# b = [0.000224, -0.0001933]
# (cases a4/b4 then take kglobal_min = 0.9, Table 4.6, unless [cases.a4] sets kglobal_min)

[constraints]
friction = true      # Coulomb + viscous friction in the drive model

[outputs]
directory = "oga-run"   # result folder (relative to the working directory)
report = true           # write index.html + PNGs (needs matplotlib: pip install oga-rs[plot])
export = "csv"          # per-sample gain table: "csv", "json" or "none"
overwrite = false       # replace existing results
"""


def default_template() -> str:
    """The commented job template printed by ``oga run --print-default``."""
    return DEFAULT_TEMPLATE


@dataclass
class CaseSpec:
    name: str
    method: str  # "r0", "a" or "b"
    gains: str  # "fixed" or one of CASE_GAINS's values
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass
class Job:
    source: Path | None
    machine: str
    part: Path
    feed: float = 3.0
    te: float | None = None
    tilt_deg: float = 5.0
    yaw_deg: float = 0.0
    controller: str = "p+ffw"
    #: GPC design overrides ([gpc] table): lam (axis -> λ), n1, n2, nu, c_factors, a, b.
    gpc: dict[str, Any] = field(default_factory=dict)
    tool: dict[str, Any] = field(default_factory=lambda: {"kind": "ball", "R": 5.0, "r": 5.0})
    axes: list[str] = field(default_factory=list)
    fixed_axes: list[str] = field(default_factory=list)
    initial_kp: dict[str, float] = field(default_factory=dict)
    initial_kf: dict[str, float] = field(default_factory=dict)
    from_r0: bool = True
    cases: list[CaseSpec] = field(default_factory=list)
    r0_mode: str = "search"
    friction: bool = True
    output: Path = Path("oga-run")
    report: bool = True
    export: str = "csv"
    overwrite: bool = False


# ------------------------------------------------------------------ parsing helpers
class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def err(self, key: str, msg: str) -> JobError:
        return JobError(f"{self.source}: `{key}` {msg}")

    def check_keys(self, table: dict, allowed: set[str], prefix: str) -> None:
        for k in table:
            if k not in allowed:
                full = f"{prefix}{k}"
                raise JobError(f"{self.source}: unknown key `{full}` (allowed here: {', '.join(sorted(allowed))})")

    def table(self, d: dict, key: str, prefix: str = "") -> dict:
        v = d.get(key, {})
        if not isinstance(v, dict):
            raise self.err(prefix + key, f"must be a table, got {type(v).__name__}")
        return v

    def num(
        self, d: dict, key: str, default, prefix: str = "", *, positive: bool = False, minimum: float | None = None
    ):
        if key not in d:
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(prefix + key, f"must be a number, got {v!r}")
        v = float(v)
        if v != v or v in (float("inf"), float("-inf")):
            raise self.err(prefix + key, f"must be finite, got {v}")
        if positive and not v > 0:
            raise self.err(prefix + key, f"must be > 0, got {v:g}")
        if minimum is not None and v < minimum:
            raise self.err(prefix + key, f"must be >= {minimum:g}, got {v:g}")
        return v

    def integer(self, d: dict, key: str, default, prefix: str = "", minimum: int = 1):
        if key not in d:
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(prefix + key, f"must be an integer, got {v!r}")
        if v < minimum:
            raise self.err(prefix + key, f"must be >= {minimum}, got {v}")
        return v

    def string(self, d: dict, key: str, default, prefix: str = "", choices: tuple[str, ...] | None = None):
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.err(prefix + key, f"must be a string, got {v!r}")
        if choices is not None and v.lower() not in choices:
            raise self.err(prefix + key, f"must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
        return v.lower() if choices is not None else v

    def boolean(self, d: dict, key: str, default, prefix: str = ""):
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, bool):
            raise self.err(prefix + key, f"must be true or false, got {v!r}")
        return v

    def axes(self, d: dict, key: str, prefix: str = "") -> list[str]:
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(a, str) for a in v):
            raise self.err(prefix + key, f"must be a list of axis names, got {v!r}")
        for a in v:
            if a not in AXES:
                raise self.err(prefix + key, f"names unknown axis {a!r} (expected one of {', '.join(AXES)})")
        return list(v)

    def gains(self, d: dict, key: str, prefix: str = "") -> dict[str, float]:
        v = d.get(key, {})
        if not isinstance(v, dict):
            raise self.err(prefix + key, f"must be a table AXIS = value, got {v!r}")
        out = {}
        for a, g in v.items():
            if a not in AXES:
                raise self.err(f"{prefix}{key}.{a}", f"is an unknown axis (expected one of {', '.join(AXES)})")
            out[a] = self.num(v, a, None, prefix=f"{prefix}{key}.", positive=False, minimum=0.0)
        return out


def _parse_case(name: str, ctx: _Ctx) -> tuple[str, str]:
    if not isinstance(name, str):
        raise ctx.err("cases.run", f"entries must be strings, got {name!r}")
    n = name.strip().lower()
    if n == "r0":
        return "r0", "fixed"
    if len(n) == 2 and n[0] in "ab" and n[1] in CASE_GAINS:
        return n[0], CASE_GAINS[n[1]]
    raise ctx.err("cases.run", f"entry {name!r} is not a case (r0, a1..a4, b1..b4)")


def parse_job(text: str, source: str | Path = "<job>", base_dir: Path | None = None) -> Job:
    """Parse and validate job TOML text. Raises :class:`JobError` with one
    readable line (malformed TOML: the line and column)."""
    src = str(source)
    ctx = _Ctx(src)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        if not re.search(r"line \d+", msg):
            # tomllib says "(at end of document)" for unclosed constructs: name the last line
            n = text.count("\n") + (0 if text.endswith("\n") else 1)
            msg += f" (line {max(n, 1)}, the end of the file)"
        raise JobError(f"{src}: malformed TOML: {msg}") from None
    top = {
        "machine",
        "part",
        "feed",
        "te",
        "tilt_deg",
        "yaw_deg",
        "controller",
        "gpc",
        "tool",
        "gains",
        "cases",
        "constraints",
        "outputs",
    }
    ctx.check_keys(d, top, "")
    if "part" not in d:
        raise JobError(f"{src}: missing required key `part` (the part program)")
    base = base_dir if base_dir is not None else Path.cwd()

    def resolve(p: str) -> Path:
        pp = Path(p).expanduser()
        if pp.is_absolute():
            return pp
        for root in (base, Path.cwd(), _REPO):
            if (root / pp).exists():
                return root / pp
        return base / pp

    job = Job(
        source=Path(src) if src != "<job>" else None, machine="mikron_ucp710", part=resolve(ctx.string(d, "part", ""))
    )
    machine = ctx.string(d, "machine", "mikron_ucp710")
    job.machine = machine if machine.lower() in ("mikron_ucp710", "mikron") else str(resolve(machine))
    job.feed = ctx.num(d, "feed", 3.0, positive=True)
    te = ctx.num(d, "te", 0.0, minimum=0.0)
    job.te = te if te > 0 else None
    job.tilt_deg = ctx.num(d, "tilt_deg", 5.0)
    job.yaw_deg = ctx.num(d, "yaw_deg", 0.0)
    job.controller = ctx.string(d, "controller", "p+ffw", choices=CONTROLLERS)
    job.gpc = _parse_gpc(d, ctx, job.controller, job.te)

    tool = ctx.table(d, "tool")
    ctx.check_keys(tool, {"kind", "R", "r"}, "tool.")
    kind = ctx.string(tool, "kind", "ball", "tool.", choices=TOOL_KINDS)
    R = ctx.num(tool, "R", None, "tool.", positive=True)
    r = ctx.num(tool, "r", None, "tool.", positive=True)
    if kind == "ball":
        R = R if R is not None else (r if r is not None else 5.0)
        r = r if r is not None else R
        if abs(R - r) > 1e-12:
            raise ctx.err("tool.r", f"must equal tool.R for a ball tool (R = {R:g}, r = {r:g})")
    elif kind == "toric":
        if R is None or r is None:
            raise ctx.err("tool", 'kind "toric" needs both R and r')
    else:
        if R is None:
            raise ctx.err("tool.R", 'is required for kind "flat"')
        r = 0.0 if r is None else r
    if r is not None and R is not None and r > R:
        raise ctx.err("tool.r", f"= {r:g} mm exceeds tool.R = {R:g} mm")
    job.tool = {"kind": kind, "R": float(R), "r": float(r)}

    gains = ctx.table(d, "gains")
    ctx.check_keys(gains, {"axes", "fixed_axes", "initial_kp", "initial_kf", "from_r0"}, "gains.")
    job.axes = ctx.axes(gains, "axes", "gains.")
    job.fixed_axes = ctx.axes(gains, "fixed_axes", "gains.")
    job.initial_kp = ctx.gains(gains, "initial_kp", "gains.")
    job.initial_kf = ctx.gains(gains, "initial_kf", "gains.")
    job.from_r0 = ctx.boolean(gains, "from_r0", True, "gains.")

    cases = ctx.table(d, "cases")
    run = cases.get("run", ["r0", "a2", "b3"])
    if not isinstance(run, list) or not run:
        raise ctx.err("cases.run", f"must be a non-empty list of case names, got {run!r}")
    names = [str(c).strip().lower() if isinstance(c, str) else c for c in run]
    specs = []
    seen = set()
    for c in names:
        method, g = _parse_case(c, ctx)
        if c in seen:
            raise ctx.err("cases.run", f"lists {c!r} twice")
        seen.add(c)
        if job.controller == "gpc" and g not in ("fixed", "global"):
            raise ctx.err(
                "cases.run",
                f"lists {c!r}, but the GPC (RST) controller has no K^P or K^F: "
                f'with controller = "gpc" only r0, a4 and b4 exist (Ch.4 §3.2)',
            )
        specs.append(CaseSpec(c, method, g))
    allowed_cases = {"run", "r0"} | {f"{m}{i}" for m in "ab" for i in CASE_GAINS}
    ctx.check_keys(cases, allowed_cases, "cases.")
    job.r0_mode = ctx.string(cases, "r0", "search", "cases.", choices=("search", "initial"))
    for spec in specs:
        if spec.method == "r0":
            continue
        over = cases.get(spec.name, {})
        prefix = f"cases.{spec.name}."
        if not isinstance(over, dict):
            raise ctx.err(f"cases.{spec.name}", "must be a table of overrides")
        ctx.check_keys(over, CASE_KEYS, prefix)
        o: dict[str, Any] = {}
        if "p0" in over:
            o["p0"] = ctx.integer(over, "p0", None, prefix, minimum=2)
        if "t0" in over and isinstance(over["t0"], str):
            if over["t0"] != "sweep":
                raise ctx.err(
                    prefix + "t0", f'must be a number in (0, 1] (2.55) or "sweep" (Table 3.8), got {over["t0"]!r}'
                )
            o["t0"] = "sweep"
        elif "t0" in over:
            t0 = ctx.num(over, "t0", None, prefix, positive=True)
            if t0 > 1.0:
                raise ctx.err(prefix + "t0", f"must lie in (0, 1] (2.55), got {t0:g}")
            o["t0"] = t0
        if "fallback" in over:
            o["fallback"] = ctx.boolean(over, "fallback", False, prefix)
        if "combination" in over:
            o["combination"] = ctx.string(
                over, "combination", "auto", prefix, choices=("auto", "exhaustive", "descent")
            )
        if "horizon" in over:
            o["horizon"] = ctx.integer(over, "horizon", None, prefix, minimum=1)
        for k in ("k_l", "c0"):
            if k in over:
                o[k] = ctx.num(over, k, None, prefix, positive=True)
        for k in ("lambda_p", "lambda_f"):
            if k in over:
                o[k] = ctx.num(over, k, None, prefix, minimum=0.0)
        if "kglobal_min" in over:
            o["kglobal_min"] = ctx.num(over, "kglobal_min", None, prefix, positive=True)
        if "fixed_axes" in over:
            o["fixed_axes"] = ctx.axes(over, "fixed_axes", prefix)
        for k in ("initial_kp", "initial_kf"):
            if k in over:
                o[k] = ctx.gains(over, k, prefix)
        spec.overrides = o
    # overrides for cases that are not run are a likely typo
    for k in cases:
        if k not in ("run", "r0") and k not in seen:
            raise ctx.err(f"cases.{k}", f"has overrides but {k!r} is not in cases.run")
    job.cases = specs

    cons = ctx.table(d, "constraints")
    ctx.check_keys(cons, {"friction"}, "constraints.")
    job.friction = ctx.boolean(cons, "friction", True, "constraints.")

    outs = ctx.table(d, "outputs")
    ctx.check_keys(outs, {"directory", "report", "export", "overwrite"}, "outputs.")
    job.output = Path(ctx.string(outs, "directory", "oga-run", "outputs.")).expanduser()
    job.report = ctx.boolean(outs, "report", True, "outputs.")
    job.export = ctx.string(outs, "export", "csv", "outputs.", choices=EXPORT_FORMATS)
    job.overwrite = ctx.boolean(outs, "overwrite", False, "outputs.")
    return job


def _parse_gpc(d: dict, ctx: _Ctx, controller: str, te: float | None) -> dict[str, Any]:
    """The [gpc] table: design overrides of Table 4.5 / model (4.10)."""
    if "gpc" in d and controller != "gpc":
        raise ctx.err("gpc", f'is given but `controller` = "{controller}"; set controller = "gpc" or remove the table')
    g = ctx.table(d, "gpc")
    ctx.check_keys(g, GPC_KEYS, "gpc.")
    out: dict[str, Any] = {}
    if "lambda" in g:
        lam = g["lambda"]
        out["lam"] = (
            ctx.gains(g, "lambda", "gpc.") if isinstance(lam, dict) else ctx.num(g, "lambda", None, "gpc.", minimum=0.0)
        )
    for k in ("n1", "n2", "nu"):
        if k in g:
            out[k] = ctx.integer(g, k, None, "gpc.", minimum=1)
    for k in ("a", "b"):
        if k in g:
            v = g[k]
            if (
                not isinstance(v, list)
                or not v
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
            ):
                raise ctx.err(f"gpc.{k}", f"must be a non-empty list of numbers, got {v!r}")
            out[k] = [float(x) for x in v]
    if ("a" in out) != ("b" in out):
        raise ctx.err("gpc", "needs both `a` and `b` (the model A y = B u(t-1)) or neither")
    if "c_factors" in g:
        v = g["c_factors"]
        if (
            not isinstance(v, list)
            or not v
            or not all(
                isinstance(f, list) and f and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in f)
                for f in v
            )
        ):
            raise ctx.err("gpc.c_factors", f"must be a list of polynomial factors (lists of numbers), got {v!r}")
        out["c_factors"] = [[float(x) for x in f] for f in v]
    if controller == "gpc" and "a" not in out and te is not None and abs(te - 0.001) > 1e-12:
        raise ctx.err(
            "te",
            f"= {te:g} s, but the default GPC model (4.10) is identified at Te = 0.001 s: "
            "set te = 0.001 or give gpc.a and gpc.b identified at this Te",
        )
    return out


def _gpc_controllers(job: Job, axes, te: float):
    """The RST controllers of a GPC job, one per axis (Table 4.5 unless [gpc] overrides)."""
    from .gpc import design_table_4_5

    g = dict(job.gpc)
    if "a" not in g and abs(te - 0.001) > 1e-12:
        raise JobError(
            f"{job.source or '<job>'}: the default GPC model (4.10) is identified at Te = 0.001 s but the "
            f"setpoints are sampled at {te:g} s: set te = 0.001 or give gpc.a and gpc.b"
        )
    try:
        return design_table_4_5(
            tuple(axes),
            lam=g.get("lam"),
            a=g.get("a"),
            b=g.get("b"),
            n1=g.get("n1"),
            n2=g.get("n2"),
            nu=g.get("nu"),
            c_factors=g.get("c_factors"),
        )
    except ValueError as e:
        raise JobError(f"{job.source or '<job>'}: [gpc] design failed: {e}") from None


def load_job(path: str | Path) -> Job:
    """Read and validate a job file (see :func:`default_template`)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"job file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise JobError(f"{p}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    return parse_job(text, p, base_dir=p.resolve().parent)


def _safe(name: str) -> str:
    return name.replace("(", "_").replace(")", "")


def run_job(job: Job, *, progress: Callable[[str], Any] | None = None) -> dict[str, Any]:
    """Run a job: plan the part, run its cases, save each result under
    ``job.output/<case>/``, then the optional report and gain-table exports.

    Returns ``{"results": {case: SearchResult}, "rows": [...], "paths": {...},
    "samples", "plan_time_s", "cycle_time_s"}``; ``rows`` are
    :func:`oga_rs.cli._row` dictionaries (metrics for the table / ``--json``).
    """
    from . import search
    from .cli import _gains_of, _row
    from .contour import Tool
    from .io import read_toolpath
    from .machine import Machine
    from .planning import plan

    say = progress or (lambda msg: None)
    if not job.part.exists():
        raise FileNotFoundError(f"part program not found: {job.part}")
    if job.machine.lower() in ("mikron_ucp710", "mikron"):
        machine = Machine.mikron_ucp710()
    else:
        mp = Path(job.machine)
        if not mp.exists():
            raise FileNotFoundError(f"machine file not found: {mp}")
        machine = Machine.from_toml(mp)
    out = Path(job.output)
    if out.exists() and any(out.iterdir()) and not job.overwrite:
        raise FileExistsError(
            f"{out} exists and is not empty; set outputs.overwrite = true or choose another directory"
        )
    tool = Tool(job.tool["kind"], job.tool["R"], job.tool["r"])
    say("planning")
    t0 = time.perf_counter()
    setpoints, rep = plan(machine, read_toolpath(job.part), feed=job.feed, te=job.te, return_report=True)
    t_plan = time.perf_counter() - t0
    axes = tuple(job.axes) or None
    rst = None
    if job.controller == "gpc":
        axes = axes or search.moving_axes(setpoints)
        rst = _gpc_controllers(job, axes, rep.te)
    common = dict(tool=tool, tilt_deg=job.tilt_deg, yaw_deg=job.yaw_deg, axes=axes)
    results: dict[str, Any] = {}
    r0 = None
    for spec in job.cases:
        if spec.method == "r0":
            say("r0")
            cfg = search.OgaConfig(friction=job.friction)
            if rst is not None:
                # the GPC reference case f2a (Table 4.3): the RST controller with K^global = 1
                r0 = search.fixed(machine, setpoints, config=cfg, rst=rst, **common)
            elif job.r0_mode == "search":
                r0 = search.best_fixed(machine, setpoints, config=cfg, **common)
            else:
                r0 = search.fixed(
                    machine, setpoints, kp=job.initial_kp or None, kf=job.initial_kf or None, config=cfg, **common
                )
            results["r0"] = r0
            continue
        o = dict(spec.overrides)
        fixed_axes = o.pop("fixed_axes", job.fixed_axes)
        kp0 = dict(job.initial_kp)
        kf0 = dict(job.initial_kf)
        if job.from_r0 and r0 is not None:
            kp0.update(_gains_of(r0, "kp"))
            kf0.update(_gains_of(r0, "kf"))
        kp0.update(o.pop("initial_kp", {}))
        kf0.update(o.pop("initial_kf", {}))
        if rst is not None:
            o.setdefault("kglobal_min", GPC_KGLOBAL_MIN)
            kp0, kf0 = {}, {}
        cfg = search.OgaConfig(friction=job.friction, **o)
        label = f"{'GPC+' if rst is not None else ''}OGA({spec.method}{spec.name[1]})"
        say(label)
        fn = search.oga_a if spec.method == "a" else search.oga_b
        results[label] = fn(
            machine,
            setpoints,
            gains=spec.gains,
            fixed_axes=fixed_axes,
            initial_kp=kp0 or None,
            initial_kf=kf0 or None,
            config=cfg,
            rst=rst,
            **common,
        )
    r0_mean = results["r0"].mean_abs_um if "r0" in results else None
    rows = [_row(name, res, None if name == "r0" else r0_mean) for name, res in results.items()]
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Any] = {"results": {}, "exports": {}}
    for name, res in results.items():
        paths["results"][name] = str(res.save(out / _safe(name), overwrite=job.overwrite))
    import polars as pl

    pl.DataFrame(rows).write_parquet(out / "summary.parquet")
    if job.export != "none":
        from .export import export_gains

        for name, res in results.items():
            f = out / f"{_safe(name)}_gains.{job.export}"
            paths["exports"][name] = str(export_gains(res, f, format=job.export, overwrite=job.overwrite, case=name))
    if job.report:
        say("report")
        from .report import write_report

        paths["report"] = str(write_report(results, out, machine, overwrite=job.overwrite))
    return {
        "results": results,
        "rows": rows,
        "paths": paths,
        "samples": setpoints.height,
        "plan_time_s": t_plan,
        "cycle_time_s": rep.cycle_time,
        "te": rep.te,
    }
