"""One job, one pipeline: plan → r0 → cases → save → report.

``oga demo``, ``oga run`` and ``oga batch`` all describe their work as a
:class:`Job` and hand it to :func:`run_job`; only the way the job is written
differs (the demo's command-line flags, a job file read by
:mod:`oga_rs.job`, a batch's settings plus the library's parts).

The reference case **r0** is the thesis's "classical control" case (Ch.3
§1.3, Table 3.9): one set of fixed gains for the whole part. ``Job.r0_mode``
says where its gains come from:

* ``"search"`` - the best fixed gains on this part (:func:`oga_rs.search.best_fixed`,
  the grid of Ch.3 §1.3);
* ``"initial"`` - the job's initial gains, Table 3.2's best fixed gains of the
  thesis part for every axis the job leaves out (:func:`oga_rs.search.fixed`).

With the GPC controller (Ch.4 §3) r0 is the RST loop at K^global = 1 (case
f2a of Table 4.3). OGA cases that follow r0 start from its gains when
``Job.from_r0`` is set, and the summary rows state every case's improvement
against r0.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .machine import Machine
    from .planning import PlanReport
    from .search import SearchResult

__all__ = [
    "BUNDLED_MACHINES",
    "CASE_GAINS",
    "GPC_KGLOBAL_MIN",
    "CaseSpec",
    "Job",
    "JobError",
    "gains_of",
    "load_machine",
    "result_folder",
    "run_job",
    "summary_row",
]

#: Case number → the ``gains`` argument of :func:`oga_rs.search.oga_a` / ``oga_b``.
CASE_GAINS = {"1": "kp", "2": "kf", "3": "both", "4": "global"}
#: Names of the bundled Mikron UCP 710 in a job's ``machine`` key.
BUNDLED_MACHINES = ("mikron_ucp710", "mikron")
#: K^global,min of Table 4.6 (the GPC experiment at Te = 1 ms): the default lower bound of a4/b4 with controller "gpc".
GPC_KGLOBAL_MIN = 0.9


class JobError(ValueError):
    """An invalid job: the message names the file and the offending key."""


@dataclass
class CaseSpec:
    """One case of a job.

    Attributes
    ----------
    name : str
        The case as the job names it: ``"r0"``, ``"a1"``..``"a4"``,
        ``"b1"``..``"b4"`` or ``"optimise"``.
    method : str
        ``"r0"``, ``"a"`` (OGA(a)), ``"b"`` (OGA(b)) or ``"optimise"``.
    gains : str
        ``"fixed"`` for r0, else one of :data:`CASE_GAINS`'s values
        (``"kp"``, ``"kf"``, ``"both"``, ``"global"``).
    overrides : dict
        This case's :class:`~oga_rs.search.OgaConfig` fields plus ``fixed_axes``,
        ``initial_kp``, ``initial_kf`` (K^P m/min/mm, K^F unitless), and
        ``max_evaluations`` for ``"optimise"``.
    """

    name: str
    method: str
    gains: str
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass
class Job:
    """Everything a run needs (an OGA-GUI session of thesis Ch.4 §4).

    Attributes
    ----------
    source : pathlib.Path or None
        The job file (error messages).
    machine : str
        ``"mikron_ucp710"`` or a machine TOML path.
    part : pathlib.Path
        The part program.
    feed : float
        Programmed feed F_prog, m/min.
    te : float or None
        Sampling period, s (``None``: the machine's T_e).
    tilt_deg, yaw_deg : float
        Tool orientation θt, θn (Fig 1.3), deg.
    controller : str
        ``"p+ffw"`` or ``"gpc"`` (the RST controller of Ch.4 §3).
    gpc : dict
        GPC design overrides: ``lam`` (axis → λ), ``n1``, ``n2``, ``nu``,
        ``c_factors``, ``a``, ``b``.
    tool : dict
        ``kind`` and radii ``R``, ``r``, mm.
    axes, fixed_axes : list of str
        Simulated axes (empty: the moving ones) and axes that keep their initial gains.
    initial_kp, initial_kf : dict of str to float
        Initial gains (2.45): K^P m/min/mm (rotary rad/min/mrad), K^F unitless;
        absent axes take Table 3.2's.
    from_r0 : bool
        OGA cases after r0 start from r0's gains.
    cases : list of CaseSpec
        The cases, in run order.
    r0_mode : str
        ``"search"`` (best fixed gains) or ``"initial"`` (the initial gains).
    config : dict
        :class:`~oga_rs.search.OgaConfig` fields for every case (r0 included).
    friction : bool
        Coulomb + viscous friction in the drive model.
    plan : dict
        Keyword arguments of :func:`oga_rs.plan` (``[plan]`` table):
        ``interpolation``, ``method``, ``flips``, ``feed_override``, ``margin``,
        the spline tolerances (mm, deg) and the path gates (mm, deg), ``clearance`` (mm).
    output : pathlib.Path
        The result folder.
    report : bool
        Write ``index.html`` and the figures.
    export : str
        Per-sample gain table: ``"csv"``, ``"json"`` or ``"none"``.
    overwrite : bool
        Replace existing results.
    part_format : str or None
        Toolpath format of the part (``None``: from the extension or the
        content; job key ``format``, CLI ``--format``).
    """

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
    #: OgaConfig fields for every case (r0 included); a case's overrides win.
    config: dict[str, Any] = field(default_factory=dict)
    friction: bool = True
    #: Keyword arguments of :func:`oga_rs.plan` ([plan] table: interpolation, flips, gates, ...).
    plan: dict[str, Any] = field(default_factory=dict)
    output: Path = Path("oga-run")
    report: bool = True
    export: str = "csv"
    overwrite: bool = False
    part_format: str | None = None


def load_machine(spec: str) -> Machine:
    """The machine a job names.

    Parameters
    ----------
    spec : str
        ``"mikron_ucp710"`` (or ``"mikron"``) for the bundled Mikron UCP 710,
        the path of a machine TOML file, or the name of another bundled
        machine (``oga_rs.data.machines()``, e.g. ``"generic_bc_trunnion"``).

    Returns
    -------
    Machine
        The validated machine description.
    """
    from .machine import Machine

    if spec.lower() in BUNDLED_MACHINES:
        return Machine.mikron_ucp710()
    mp = Path(spec)
    if not mp.exists():
        from . import data

        if spec in data.machines():
            return Machine.bundled(spec)
        raise FileNotFoundError(f"machine file not found: {mp}")
    return Machine.from_toml(mp)


def gains_of(res: SearchResult, kind: str) -> dict[str, float]:
    """The first-sample gains of a result's schedule.

    Parameters
    ----------
    res : SearchResult
        A search result (its ``schedule`` has ``kp_<axis>``/``kf_<axis>`` columns).
    kind : str
        ``"kp"`` (K^P, m/min/mm; rotary rad/min/mrad), ``"kf"`` (K^F, unitless)
        or ``"kg"`` (K^global, unitless).

    Returns
    -------
    dict of str to float
        Axis name → gain at the first sample (for r0: its fixed gains).
    """
    prefix = f"{kind}_"
    return {c[len(prefix) :]: float(res.schedule[c][0]) for c in res.schedule.columns if c.startswith(prefix)}


def summary_row(case: str, res: SearchResult, r0_mean: float | None) -> dict[str, Any]:
    """One row of the results table of ``oga demo`` / ``oga run`` (and ``summary.parquet``).

    Parameters
    ----------
    case : str
        The case label.
    res : SearchResult
        The case's result.
    r0_mean : float or None
        Mean |ε_C| (3.4) of r0, µm; ``None`` for r0 itself (no improvement).

    Returns
    -------
    dict
        ``case``, ``gains``, ``mean_abs_um`` and ``max_abs_um`` (µm),
        ``improvement`` (1 - mean / r0's mean, unitless, or ``None``), the worst
        utilisation of each constraint over the simulated axes (``v_util``,
        ``a_util``, ``j_util``, ``i_util``, ``di_util``; 1.0 = at the limit),
        ``hold_infeasible`` (instants), ``vs_initial`` (mean |ε_C| against the
        case's simulated initial gains, unitless: -0.2 = 20 % lower, ``None`` when
        unknown), ``fallback`` (the search ended worse and returned its initial
        schedule, ``OgaConfig.fallback``) and ``time_s`` (wall time of the search, s).
    """
    util = res.utilisation

    def worst(col: str) -> float:
        return float(util[col].max())  # pyright: ignore[reportArgumentType]  (a float column's max)

    return {
        "case": case,
        "gains": res.gains,
        "mean_abs_um": res.mean_abs_um,
        "max_abs_um": float(res.metrics["max_abs_um"]),
        "improvement": None if r0_mean is None else 1.0 - res.mean_abs_um / r0_mean,
        "v_util": worst("v_util"),
        "a_util": worst("a_util"),
        "j_util": worst("j_util"),
        "i_util": worst("i_util"),
        "di_util": worst("di_util"),
        "hold_infeasible": int(res.counts.get("infeasible_hold_instants", 0)),
        "vs_initial": res.vs_initial,
        "fallback": bool(res.counts.get("fallback", False)),
        "time_s": res.wall_time_s,
    }


def result_folder(label: str) -> str:
    """The folder name of a saved case: the label without parentheses.

    Parameters
    ----------
    label : str
        A case label such as ``"OGA(b3)"``.

    Returns
    -------
    str
        ``"OGA_b3"`` for ``"OGA(b3)"``; other labels unchanged.
    """
    return label.replace("(", "_").replace(")", "")


def case_label(spec: CaseSpec, gpc: bool) -> str:
    """The label of a case in tables, reports and folders: ``r0``, ``OGA(a2)``, ``GPC+OGA(a4)``, ``optimise``.

    Parameters
    ----------
    spec : CaseSpec
        The case.
    gpc : bool
        Whether the job runs the GPC (RST) controller.

    Returns
    -------
    str
        The label.
    """
    if spec.method in ("r0", "optimise"):
        return spec.name
    return f"{'GPC+' if gpc else ''}OGA({spec.method}{spec.name[1]})"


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


def run_job(
    job: Job,
    *,
    progress: Callable[[str], Any] | None = None,
    on_plan: Callable[[Machine, Any, PlanReport, float], Any] | None = None,
    by_case_name: bool = False,
    summary: bool = True,
    report_optional: bool = False,
) -> dict[str, Any]:
    """Run a job: plan the part, run r0 and the cases, save each result, write the report and exports.

    Parameters
    ----------
    job : Job
        The job (machine, part, feed in m/min, T_e in s, tool in mm, tilt/yaw
        in deg, controller, cases, outputs).
    progress : callable, optional
        Called with the stage name (``"planning"``, the case label, ``"report"``).
    on_plan : callable, optional
        Called as ``on_plan(machine, setpoints, plan_report, plan_time_s)``
        once the setpoints are planned, before the first case runs.
    by_case_name : bool
        Key results and folders by the job's case names (``"r0"``, ``"b2"``;
        ``oga batch``) instead of their labels (``"r0"``, ``"OGA(b2)"``).
    summary : bool
        Write ``summary.parquet`` (one :func:`summary_row` per case).
    report_optional : bool
        When matplotlib is missing, skip the report and record the reason
        under ``paths["report_skipped"]`` instead of raising ``ImportError``.

    Returns
    -------
    dict
        ``results`` (label → :class:`~oga_rs.search.SearchResult`, in run
        order), ``rows`` (:func:`summary_row` dictionaries), ``paths``
        (``results``: label → folder, ``exports``: label → file, ``report``:
        ``index.html``), ``times`` (label → wall time of the case, s),
        ``samples`` (setpoints), ``warnings`` (the part reader's),
        ``search_warnings`` (``"case: message"`` of every case that ended worse
        than its initial gains, :class:`~oga_rs.search.WorseThanInitialWarning`,
        caught here so that the run goes on), ``te`` (s), ``plan_time_s`` (s),
        ``cycle_time_s`` (s), ``machine`` and ``plan_report``.
    """
    from . import search
    from .contour import Tool
    from .io import read_toolpath_with_warnings
    from .planning import plan

    say = progress or (lambda msg: None)
    if not job.part.exists():
        raise FileNotFoundError(f"part program not found: {job.part}")
    machine = load_machine(job.machine)
    out = Path(job.output)
    if out.exists() and any(out.iterdir()) and not job.overwrite:
        raise FileExistsError(
            f"{out} exists and is not empty; set outputs.overwrite = true or choose another directory"
        )
    tool = Tool(job.tool["kind"], job.tool["R"], job.tool["r"])
    say("planning")
    t0 = time.perf_counter()
    toolpath, part_warnings = read_toolpath_with_warnings(job.part, job.part_format, travel=machine)
    setpoints, rep = plan(machine, toolpath, feed=job.feed, te=job.te, return_report=True, **job.plan)
    t_plan = time.perf_counter() - t0
    if on_plan is not None:
        on_plan(machine, setpoints, rep, t_plan)
    axes = tuple(job.axes) or None
    rst = None
    if job.controller == "gpc":
        axes = axes or search.moving_axes(setpoints)
        rst = _gpc_controllers(job, axes, rep.te)
    common: dict[str, Any] = dict(tool=tool, tilt_deg=job.tilt_deg, yaw_deg=job.yaw_deg, axes=axes)
    results: dict[str, Any] = {}
    times: dict[str, float] = {}
    r0 = None
    r0_key = None
    # A search that ends worse than its initial gains warns (WorseThanInitialWarning);
    # the run goes on, and the messages come back for the caller to show.
    search_warnings: list[str] = []
    for spec in job.cases:
        key = spec.name if by_case_name else case_label(spec, rst is not None)
        say(key)
        t_case = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", search.WorseThanInitialWarning)
            if spec.method == "r0":
                cfg = search.OgaConfig(friction=job.friction, **job.config)
                if rst is not None:
                    # the GPC reference case f2a (Table 4.3): the RST controller with K^global = 1
                    res = search.fixed(machine, setpoints, config=cfg, rst=rst, **common)
                elif job.r0_mode == "search":
                    res = search.best_fixed(machine, setpoints, config=cfg, **common)
                else:
                    res = search.fixed(
                        machine, setpoints, kp=job.initial_kp or None, kf=job.initial_kf or None, config=cfg, **common
                    )
                r0 = res
            else:
                o = dict(spec.overrides)
                fixed_axes = o.pop("fixed_axes", job.fixed_axes)
                kp0 = dict(job.initial_kp)
                kf0 = dict(job.initial_kf)
                if job.from_r0 and r0 is not None:
                    kp0.update(gains_of(r0, "kp"))
                    kf0.update(gains_of(r0, "kf"))
                kp0.update(o.pop("initial_kp", {}))
                kf0.update(o.pop("initial_kf", {}))
                o = {**job.config, **o}
                if rst is not None:
                    o.setdefault("kglobal_min", GPC_KGLOBAL_MIN)
                    kp0, kf0 = {}, {}
                if spec.method == "optimise":
                    budget = {"max_evaluations": o.pop("max_evaluations")} if "max_evaluations" in o else {}
                    cfg = search.OgaConfig(friction=job.friction, **o)
                    res = search.optimise(
                        machine,
                        setpoints,
                        gains=spec.gains,
                        warm_start=r0,
                        fixed_axes=fixed_axes,
                        config=cfg,
                        **budget,
                        **common,
                    )
                else:
                    cfg = search.OgaConfig(friction=job.friction, **o)
                    fn = search.oga_a if spec.method == "a" else search.oga_b
                    res = fn(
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
        for w in caught:
            if issubclass(w.category, search.WorseThanInitialWarning):
                search_warnings.append(f"{key}: {w.message}")
            else:  # not ours to handle: pass it on unchanged
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
        if spec.method == "r0":
            r0_key = key
        results[key] = res
        times[key] = time.perf_counter() - t_case
    r0_mean = r0.mean_abs_um if r0 is not None else None
    rows = [summary_row(name, res, None if name == r0_key else r0_mean) for name, res in results.items()]
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Any] = {"results": {}, "exports": {}}
    for name, res in results.items():
        paths["results"][name] = str(res.save(out / result_folder(name), overwrite=job.overwrite))
    if summary:
        import polars as pl

        pl.DataFrame(rows).write_parquet(out / "summary.parquet")
    if job.export != "none":
        from .export import export_gains

        for name, res in results.items():
            f = out / f"{result_folder(name)}_gains.{job.export}"
            paths["exports"][name] = str(export_gains(res, f, format=job.export, overwrite=job.overwrite, case=name))
    if job.report:
        say("report")
        try:
            from .report import write_report

            paths["report"] = str(write_report(results, out, machine, overwrite=job.overwrite))
        except ImportError as e:
            if not report_optional:
                raise
            paths["report_skipped"] = str(e)
    return {
        "results": results,
        "rows": rows,
        "paths": paths,
        "times": times,
        "samples": setpoints.height,
        "warnings": part_warnings,
        "search_warnings": search_warnings,
        "plan_time_s": t_plan,
        "cycle_time_s": rep.cycle_time,
        "te": rep.te,
        "machine": machine,
        "plan_report": rep,
    }
