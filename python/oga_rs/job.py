"""The job schema: everything an OGA-GUI session held (thesis Ch.4 §4), in TOML.

A job names the machine, the part program, the feed and sampling period, the
tool and its orientation (``tilt_deg``/``yaw_deg``), the controller, the cases
to run (``r0``, ``a1``..``a4``, ``b1``..``b4``, ``optimise``) with per-case
search settings, search settings for every case (``[config]``), the
constraint toggles and the outputs. It is the one schema of ``oga run`` (a job
file) and ``oga batch`` (the settings and each part's ``<stem>.job.toml``,
without ``part``). :func:`default_template` is a commented template
(``oga run --print-default``); :func:`load_job` / :func:`parse_job` /
:func:`job_from_mapping` parse and validate (unknown keys are errors naming
the key; the former batch spellings ``tilt``/``yaw`` are errors naming the new
key); :func:`oga_rs.pipeline.run_job` (re-exported here) runs it.

Relative ``machine`` and ``part`` paths are read relative to the job file's
folder, then the working directory; a name without a file (``part =
"thesis_like_yza"``) is a bundled one (:mod:`oga_rs.data`);
``outputs.directory`` is relative to the working directory.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from . import _core, data
from .machine import ALL_AXES
from .pipeline import BUNDLED_MACHINES, CASE_GAINS, GPC_KGLOBAL_MIN, CaseSpec, Job, JobError, run_job
from .planning import FLIP_MODES, INTERPOLATIONS, PLAN_METHODS
from .search import COMBINATIONS, TABLE_3_2_KF, TABLE_3_2_KP, OgaConfig

__all__ = [
    "CASE_GAINS",
    "GPC_KGLOBAL_MIN",
    "CaseSpec",
    "Job",
    "JobError",
    "default_template",
    "job_from_mapping",
    "load_job",
    "parse_job",
    "run_job",
]

CONTROLLERS = ("p+ffw", "gpc")
TOOL_KINDS: tuple[str, ...] = tuple(_core.TOOL_KINDS)  # the core's names (ToolKind::NAMES)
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
OPTIMISE_KEYS = {"max_evaluations", "fixed_axes"}
#: [plan]: keyword arguments of `oga_rs.plan` (name -> choices, or None for a number > 0).
PLAN_KEYS: dict[str, tuple[str, ...] | None] = {
    "interpolation": INTERPOLATIONS,
    "method": PLAN_METHODS,
    "flips": FLIP_MODES,
    "margin": None,
    "tolerance": None,
    "corner_deg": None,
    "axis_tolerance_deg": None,
    "path_tolerance": None,
    "axis_gate_deg": None,
    "clearance": None,
    "feed_override": None,
}
GPC_KEYS = {"lambda", "n1", "n2", "nu", "c_factors", "a", "b"}
TOP_KEYS = {
    "machine",
    "part",
    "format",
    "feed",
    "te",
    "tilt_deg",
    "yaw_deg",
    "controller",
    "gpc",
    "tool",
    "gains",
    "cases",
    "config",
    "constraints",
    "outputs",
    "plan",
}
#: Keys of the former batch settings, now spelled as in every job: a clear error instead of a second spelling.
RENAMED_KEYS = {"tilt": "tilt_deg", "yaw": "yaw_deg"}
#: The case names of the job schema (``cases.run`` entries).
CASE_NAMES = ("r0", *(f"{m}{i}" for m in "ab" for i in CASE_GAINS), "optimise")


DEFAULT_TEMPLATE = """\
# oga-rs job file (oga run JOB.toml). Every key is optional unless marked required.
# Units: feed m/min, te s, lengths mm, angles deg, K^P m/min/mm (rotary rad/min/mrad).

# Machine: a bundled machine (oga_rs.data.machines(), default "mikron_ucp710") or a path to a machine TOML.
machine = "mikron_ucp710"
# Part program (required): APT/CL, G-code, CSV or Parquet tool path, or a bundled part
# (oga_rs.data.parts()). Relative paths are read from the job file's folder, then the working directory.
part = "thesis_like_yza"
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
initial_kp = @TABLE_3_2_KP@
initial_kf = @TABLE_3_2_KF@
from_r0 = true

[cases]
# Cases to run, in order: r0 (reference), a1..a4 = OGA(a), b1..b4 = OGA(b);
# 1 = K^P, 2 = K^F, 3 = both, 4 = K^global; "optimise" = the whole-trajectory optimiser from r0
# (beyond the thesis). `cases = [...]` is short for this `run` list.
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

# OgaConfig fields for every case, r0 included ([cases.*] overrides win), e.g.:
# [config]
# estimator = "exact"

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

# Feedrate planning (oga_rs.plan); every key optional, defaults shown:
# [plan]
# interpolation = "spline"   # "spline": C² spline through the blocks; "linear": C_L lines, tool axis by slerp
# method = "auto"            # "auto": jerk-limited LP and FIR candidates; "fir": FIR only (faster planning)
# flips = "error"            # a cut that cannot stay on one tilt branch: "error" names the block;
#                            # "retract": stop, retract along the tool axis, reorient clear, re-approach
# feed_override = 1.0        # factor on every cutting feed (a CNC's feed override)
# margin = 0.98              # planning uses margin × the axis limits (every sample is verified at 1.0)
# tolerance = 5e-3           # spline: max distance from a block's chord, mm
# corner_deg = 10.0          # spline: turning angle above which a block point is a corner, deg
# axis_tolerance_deg = 0.1   # spline: max tool-axis angle from the blocks' interpolation, deg
# path_tolerance = 0.01      # gate on cutting samples: C_L distance from the block chords, mm
# axis_gate_deg = 0.5        # gate on cutting samples: tool-axis angle from the programmed one, deg
# clearance = 10.0           # flips = "retract": retract distance, mm (default: the machine file's, 10 on the Mikron)

[outputs]
directory = "oga-run"   # result folder (relative to the working directory)
report = true           # write index.html + PNGs (needs matplotlib: pip install oga-rs[plot])
export = "csv"          # per-sample gain table: "csv", "json" or "none"
overwrite = false       # replace existing results
"""


def _inline_table(gains: Mapping[str, float]) -> str:
    return "{ " + ", ".join(f"{a} = {g!r}" for a, g in gains.items()) + " }"


# Table 3.2's gains are written once (oga_rs.search); the template shows them.
DEFAULT_TEMPLATE = DEFAULT_TEMPLATE.replace("@TABLE_3_2_KP@", _inline_table(TABLE_3_2_KP)).replace(
    "@TABLE_3_2_KF@", _inline_table(TABLE_3_2_KF)
)


def default_template() -> str:
    """The commented job template printed by ``oga run --print-default``.

    Returns
    -------
    str
        TOML text with every key of the job schema, its default and its unit.
    """
    return DEFAULT_TEMPLATE


# ------------------------------------------------------------------ parsing helpers
class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def err(self, key: str, msg: str) -> JobError:
        return JobError(f"{self.source}: `{key}` {msg}")

    def check_keys(self, table: Mapping[str, Any], allowed: set[str], prefix: str) -> None:
        for k in table:
            if k not in allowed:
                full = f"{prefix}{k}"
                if k in RENAMED_KEYS and not prefix:
                    raise JobError(f"{self.source}: `{k}` is now spelled `{RENAMED_KEYS[k]}` (deg); rename the key")
                raise JobError(
                    f"{self.source}: unknown key `{full}` (unknown setting; allowed here: {', '.join(sorted(allowed))})"
                )

    def table(self, d: Mapping[str, Any], key: str, prefix: str = "") -> Mapping[str, Any]:
        v = d.get(key, {})
        if not isinstance(v, Mapping):
            raise self.err(prefix + key, f"must be a table, got {type(v).__name__}")
        return v

    def num(
        self,
        d: Mapping[str, Any],
        key: str,
        default,
        prefix: str = "",
        *,
        positive: bool = False,
        minimum: float | None = None,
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

    def integer(self, d: Mapping[str, Any], key: str, default, prefix: str = "", minimum: int = 1):
        if key not in d:
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(prefix + key, f"must be an integer, got {v!r}")
        if v < minimum:
            raise self.err(prefix + key, f"must be >= {minimum}, got {v}")
        return v

    def string(self, d: Mapping[str, Any], key: str, default, prefix: str = "", choices: tuple[str, ...] | None = None):
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.err(prefix + key, f"must be a string, got {v!r}")
        if choices is not None and v.lower() not in choices:
            raise self.err(prefix + key, f"must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
        return v.lower() if choices is not None else v

    def boolean(self, d: Mapping[str, Any], key: str, default, prefix: str = ""):
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, bool):
            raise self.err(prefix + key, f"must be true or false, got {v!r}")
        return v

    def axes(self, d: Mapping[str, Any], key: str, prefix: str = "") -> list[str]:
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(a, str) for a in v):
            raise self.err(prefix + key, f"must be a list of axis names, got {v!r}")
        for a in v:
            if a not in ALL_AXES:
                raise self.err(prefix + key, f"names unknown axis {a!r} (expected one of {', '.join(ALL_AXES)})")
        return list(v)

    def gains(self, d: Mapping[str, Any], key: str, prefix: str = "") -> dict[str, float]:
        v = d.get(key, {})
        if not isinstance(v, dict):
            raise self.err(prefix + key, f"must be a table AXIS = value, got {v!r}")
        out = {}
        for a in v:
            if a not in ALL_AXES:
                raise self.err(f"{prefix}{key}.{a}", f"is an unknown axis (expected one of {', '.join(ALL_AXES)})")
            out[a] = self.num(v, a, None, prefix=f"{prefix}{key}.", positive=False, minimum=0.0)
        return out


def _parse_case(name: Any, ctx: _Ctx) -> tuple[str, str]:
    if not isinstance(name, str):
        raise ctx.err("cases.run", f"entries must be strings, got {name!r}")
    n = name.strip().lower()
    if n == "r0":
        return "r0", "fixed"
    if n == "optimise":
        return "optimise", "both"
    if len(n) == 2 and n[0] in "ab" and n[1] in CASE_GAINS:
        return n[0], CASE_GAINS[n[1]]
    hint = ' (r0 with `cases.r0 = "search"` is the best fixed gains)' if n == "r0*" else ""
    raise ctx.err("cases.run", f"has an unknown case {name!r} (cases: r0, a1..a4, b1..b4, optimise){hint}")


def parse_job(text: str, source: str | Path = "<job>", base_dir: Path | None = None) -> Job:
    """Parse and validate job TOML text.

    Parameters
    ----------
    text : str
        The TOML text (see :func:`default_template`).
    source : str or path
        Name of the text in error messages (the file path).
    base_dir : path, optional
        Folder that relative ``machine`` and ``part`` paths are read from first
        (default: the working directory).

    Returns
    -------
    Job
        The validated job. Raises :class:`JobError` with one readable line
        (malformed TOML: the line and column).
    """
    src = str(source)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        if not re.search(r"line \d+", msg):
            # tomllib says "(at end of document)" for unclosed constructs: name the last line
            n = text.count("\n") + (0 if text.endswith("\n") else 1)
            msg += f" (line {max(n, 1)}, the end of the file)"
        raise JobError(f"{src}: malformed TOML: {msg}") from None
    return job_from_mapping(d, src, base_dir)


def job_from_mapping(
    d: Mapping[str, Any], source: str | Path = "<job>", base_dir: Path | None = None, *, part: Path | None = None
) -> Job:
    """Validate a job given as nested mappings (a parsed job file, or ``oga batch`` settings).

    Parameters
    ----------
    d : mapping
        The job's keys, as in a job file (see :func:`default_template`).
    source : str or path
        Name of the job in error messages.
    base_dir : path, optional
        Folder that relative ``machine`` and ``part`` paths are read from first
        (default: the working directory).
    part : path, optional
        The part program when the caller supplies it (``oga batch``: the
        library's file); ``d`` must then not name one.

    Returns
    -------
    Job
        The validated job. Raises :class:`JobError` naming the offending key.
    """
    src = str(source)
    ctx = _Ctx(src)
    if not isinstance(d, Mapping):
        raise JobError(f"{src}: a job is a table of keys, got {type(d).__name__}")
    ctx.check_keys(d, TOP_KEYS, "")
    if part is not None and "part" in d:
        raise ctx.err("part", "is given by the library; remove the key")
    if part is None and "part" not in d:
        raise JobError(f"{src}: missing required key `part` (the part program)")
    base = base_dir if base_dir is not None else Path.cwd()

    def resolve(p: str, bundled) -> Path:
        pp = Path(p).expanduser()
        if pp.is_absolute():
            return pp
        for root in (base, Path.cwd()):
            if (root / pp).exists():
                return root / pp
        try:
            return bundled(p)
        except FileNotFoundError:
            return base / pp

    job = Job(
        source=Path(src) if src != "<job>" else None,
        machine=BUNDLED_MACHINES[0],
        part=part if part is not None else resolve(ctx.string(d, "part", ""), data.resolve_part),
    )
    machine = ctx.string(d, "machine", BUNDLED_MACHINES[0])
    job.machine = machine if machine.lower() in BUNDLED_MACHINES else str(resolve(machine, data.resolve_machine))
    fmt = ctx.string(d, "format", "")
    if fmt:
        from .io._common import resolve_format

        try:
            resolve_format("part", fmt)
        except ValueError as e:
            raise ctx.err("format", str(e)) from None
        job.part_format = fmt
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
    assert R is not None and r is not None  # every kind has set both above
    job.tool = {"kind": kind, "R": float(R), "r": float(r)}

    plan_table = ctx.table(d, "plan")
    ctx.check_keys(plan_table, set(PLAN_KEYS), "plan.")
    for key, choices in PLAN_KEYS.items():
        if key in plan_table:
            job.plan[key] = (
                ctx.string(plan_table, key, None, "plan.", choices=choices)
                if choices
                else ctx.num(plan_table, key, None, "plan.", positive=True)
            )

    gains = ctx.table(d, "gains")
    ctx.check_keys(gains, {"axes", "fixed_axes", "initial_kp", "initial_kf", "from_r0"}, "gains.")
    job.axes = ctx.axes(gains, "axes", "gains.")
    job.fixed_axes = ctx.axes(gains, "fixed_axes", "gains.")
    job.initial_kp = ctx.gains(gains, "initial_kp", "gains.")
    job.initial_kf = ctx.gains(gains, "initial_kf", "gains.")
    job.from_r0 = ctx.boolean(gains, "from_r0", True, "gains.")

    cases = d.get("cases", {})
    if isinstance(cases, list):
        cases = {"run": cases}  # `cases = [...]` is short for `[cases] run = [...]`
    if not isinstance(cases, Mapping):
        raise ctx.err("cases", f"must be a table (or a list of case names), got {cases!r}")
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
    ctx.check_keys(cases, {"run", *CASE_NAMES}, "cases.")
    job.r0_mode = ctx.string(cases, "r0", "search", "cases.", choices=("search", "initial"))
    for spec in specs:
        if spec.method == "r0":
            continue
        over = cases.get(spec.name, {})
        prefix = f"cases.{spec.name}."
        if not isinstance(over, Mapping):
            raise ctx.err(f"cases.{spec.name}", "must be a table of overrides")
        ctx.check_keys(over, OPTIMISE_KEYS if spec.method == "optimise" else CASE_KEYS, prefix)
        o: dict[str, Any] = {}
        if "max_evaluations" in over:
            o["max_evaluations"] = ctx.integer(over, "max_evaluations", None, prefix, minimum=1)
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
            o["combination"] = ctx.string(over, "combination", "auto", prefix, choices=COMBINATIONS)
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
    job.config = _parse_config(d, ctx)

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


def _parse_config(d: Mapping[str, Any], ctx: _Ctx) -> dict[str, Any]:
    """The [config] table: :class:`~oga_rs.search.OgaConfig` fields for every case (the batch settings' table)."""
    cfg = ctx.table(d, "config")
    known = {f.name for f in fields(OgaConfig)} - {"friction"}
    if "friction" in cfg:
        raise ctx.err("config.friction", "is set by `constraints.friction`; move the key there")
    ctx.check_keys(cfg, known, "config.")
    c = dict(cfg)
    if c.get("kglobal_range") is not None:
        v = c["kglobal_range"]
        if not isinstance(v, list) or len(v) != 2:
            raise ctx.err("config.kglobal_range", f"must be a list [low, high], got {v!r}")
        c["kglobal_range"] = tuple(float(x) for x in v)
    t0 = c.get("t0")
    if isinstance(t0, str) and t0 != "sweep":
        raise ctx.err("config.t0", f'must be a number in (0, 1] (2.55) or "sweep" (Table 3.8), got {t0!r}')
    if "combination" in c:
        c["combination"] = ctx.string(c, "combination", "auto", "config.", choices=COMBINATIONS)
    try:
        OgaConfig(**c)
    except (TypeError, ValueError) as e:
        raise ctx.err("config", f"is invalid: {e}") from None
    return c


def _parse_gpc(d: Mapping[str, Any], ctx: _Ctx, controller: str, te: float | None) -> dict[str, Any]:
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


def load_job(path: str | Path) -> Job:
    """Read and validate a job file.

    Parameters
    ----------
    path : path
        The TOML job file (see :func:`default_template`); relative ``machine`` and
        ``part`` paths are read from its folder first.

    Returns
    -------
    Job
        The validated job (``JobError`` naming the key, ``FileNotFoundError`` for
        a missing file).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"job file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise JobError(f"{p}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    return parse_job(text, p, base_dir=p.resolve().parent)
