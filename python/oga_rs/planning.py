"""Feedrate planning: setpoints at T_e under F_prog and the axis V/A/J limits.

Thesis §1.2.4, §1.4, (1.11), (1.27), (2.30), Table 2.2. The method is written
out at the top of ``rust/src/feedrate.rs``; in short:

* geometry (``interpolation``): ``"spline"`` (default) is a C² cubic spline
  through the block C_L points and, with the same chord-length knots, through
  the block joint angles A, C (u = u(A, C)); it is cut at corners (turning
  above ``corner_deg``, default 10°) and kept linear on any block where it
  would leave the chord by more than ``tolerance`` (default 5e-3 mm) or the
  tool axis would leave the blocks' interpolation by more than
  ``axis_tolerance_deg`` (default 0.1°). This is how CNCs machine G1 CAM
  output: linear interpolation of CAM facets (sagitta up to the chordal
  tolerance δ, 1e-4 mm in App. B) shows a (2.30) jerk ≈ 8δ/T_e³ at every block
  (≈ 3700 mm/s³ at 6 ms), which only a crawl can respect. On the bundled parts
  the spline stays within 1.6e-4 mm of the chords (≈ the CAM tolerance).
  ``"linear"``: C_L linear between blocks, u by slerp in the workpiece frame
  (§1.2.4, Fig 1.10). s is the C_L arc length (1.11) of the interpolated
  curve; q(s) by the IKT.
* per rest-to-rest section (sharp corners are exact stops), candidates:
  (a) the pointwise feed bound (1.27) from the joint-path derivatives at the
  sampling scale, a time-optimal V/A forward/backward pass, then a FIR
  (moving-average) jerk limitation of s(t), for several FIR lengths; (b)
  (``method="auto"``, default) a time-optimal jerk-limited profile by
  sequential linear programming in b = ṡ² (pseudo-jerk linearisation, in the
  spirit of Erkorkmaz et al. 2017; ``rust/src/jerk_lp.rs``). The verified
  candidate with the fewest samples is kept (``PlanReport.lp_sections`` says
  how many sections the LP won);
* sections longer than ``LP_MAX_GRID`` planner points are planned by the LP
  alone, in overlapping windows of bounded size (each window plans ahead to a
  stop at its end and keeps its first part; the next starts from the kept
  speeds), the FIR candidates only as a fallback;
* feeds as programmed: a block's ``feed`` holds on that block (the LP
  decelerates into a slow block and accelerates out of it only over the
  distance the limits need), ``feed`` is the default for blocks without one,
  ``feed_override`` scales every cutting feed; rapids (``motion = "rapid"``)
  run at the machine's rapid rates, with exact stops where the motion
  changes;
* every sample is then checked by the finite differences (2.30) (machine at
  rest before the first and after the last sample) and the plan is lowered
  locally and redone until no sample exceeds V^max, A^max, J^max of any axis
  or F_prog. Planning uses 98 % of the limits.

Whole program (``rust/src/program.rs``): the A sign branch and C winding of
every block are chosen for the whole toolpath at once (a shortest path over the
IKT candidates with joint-motion cost), so the table does not flip where one
branch covers the path; a toolpath with ``A, C`` columns (a joint program,
:func:`oga_rs.kinematics.toolpath_from_joints`) keeps its programmed joints
and winding. Where a cut cannot stay on one branch, :class:`PlanError` names
the block (``flips="retract"`` plans a retract instead). Moves without C_L
motion (``G0 A0 C0``) are planned in joint space. Every cutting sample's C_L
and tool axis is checked against the programmed path (chord; slerp of the
programmed axes, or joint-linear for joint programs): :class:`PlanError`
names the worst block beyond the tolerance; the report gives the worst
cutting and non-cutting deviations. The setpoints carry ``motion``: "feed"
(cutting), "rapid", "retract".

Public API: :func:`plan` (also ``oga_rs.plan``), :func:`utilisation`,
:class:`PlanReport`, :class:`PlanError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import polars as pl

from . import _core
from .kinematics import _axes_of, _core_of

if TYPE_CHECKING:  # pragma: no cover
    from .machine import Machine

__all__ = ["plan", "utilisation", "PlanReport", "PlanError", "SETPOINT_COLUMNS", "MOTIONS"]

AXES = ("X", "Y", "Z", "A", "C")
#: The setpoint columns on the bundled A/C machine; a B/C machine has ``B`` for ``A``
#: (the joints are :attr:`oga_rs.Machine.axes`).
SETPOINT_COLUMNS = ("t", "s", "X", "Y", "Z", "A", "C", "feed", "motion")
#: Values of the setpoints' ``motion`` column; anything but "feed" is non-cutting.
MOTIONS = ("feed", "rapid", "retract")
#: The values of :func:`plan`'s ``interpolation``, ``method`` and ``flips`` (the job file's
#: ``[plan]`` and ``oga plan`` offer the same).
INTERPOLATIONS = ("spline", "linear")
PLAN_METHODS = ("auto", "fir")
FLIP_MODES = ("error", "retract")


class PlanError(ValueError):
    """The planner cannot follow the program at a block.

    ``str(err)`` names the row, block and line and says what the program needs
    and the ways out.

    Attributes
    ----------
    message : str
        The message.
    row : int or None
        The toolpath row (0-based).
    block, line : int or None
        The row's ``block`` / ``line`` values when the toolpath has them.
    """

    def __init__(self, message: str, row: int | None = None, block: int | None = None, line: int | None = None):
        self.message = message
        self.row, self.block, self.line = row, block, line
        super().__init__(message)


_REQUIRED = ("x", "y", "z", "i", "j", "k")


@dataclass(frozen=True)
class PlanReport:
    """Summary of a plan.

    ``utilisation`` is the table of :func:`utilisation` for the returned
    setpoints; ``lower_bound_time`` is the time-optimal traversal under F_prog
    and the axis velocity and acceleration limits only (no jerk), on the same
    path; ``ratio`` = cycle / lower bound.

    Attributes
    ----------
    n_samples : int
        Setpoint samples.
    te : float
        Sampling period, s.
    cycle_time : float
        Duration of the planned motion, s.
    lower_bound_time : float
        The V/A-only time-optimal traversal, s.
    filter_time : float
        Length of the jerk-limiting FIR filter, s.
    iterations : int
        Planning iterations (verification rounds).
    path_length : float
        Length of the C_L path, mm.
    utilisation : polars.DataFrame
        :func:`utilisation` of the setpoints (ratios unitless).
    interpolation : str
        ``"spline"`` or ``"linear"``.
    sections, lp_sections : int
        Planned sections (between exact stops) and those the jerk-limited LP won.
    max_deviation : float
        Largest distance of the interpolated C_L from the block chords, mm
        (0 for ``"linear"``).
    max_axis_deviation : float
        Largest angle of the tool axis from the blocks' linear interpolation,
        deg (0 for ``"linear"``).
    linear_segments, corners, stops : int
        Blocks the spline kept linear; points where it is cut; exact stops among them.
    cutting_deviation, non_cutting_deviation : dict
        The worst deviation of the planned samples (FKT of the setpoints) from
        the programmed path on cutting ("feed") and on non-cutting samples:
        ``cl_mm`` (C_L distance from the block chord, mm), ``cl_row``,
        ``cl_block``, ``cl_line``, ``axis_deg`` (tool-axis angle from the
        slerp of the programmed axes, or from the joint-linear axis for joint
        programs, deg), ``axis_row``, ``axis_block``, ``axis_line`` (None where
        the toolpath has no such samples or columns).
    retracts : int
        Flips planned as retracts (``flips="retract"``).
    rotary_moves : int
        Moves without C_L motion planned in joint space.
    """

    n_samples: int
    te: float
    cycle_time: float
    lower_bound_time: float
    filter_time: float
    iterations: int
    path_length: float
    stops: int
    utilisation: pl.DataFrame = field(repr=False)
    interpolation: str = "spline"
    max_deviation: float = 0.0
    max_axis_deviation: float = 0.0
    linear_segments: int = 0
    corners: int = 0
    sections: int = 1
    lp_sections: int = 0
    cutting_deviation: dict = field(default_factory=dict)
    non_cutting_deviation: dict = field(default_factory=dict)
    retracts: int = 0
    rotary_moves: int = 0

    @property
    def ratio(self) -> float:
        return self.cycle_time / self.lower_bound_time if self.lower_bound_time > 0 else float("inf")


def _table(peaks: np.ndarray, limits: np.ndarray, axes: tuple[str, ...]) -> pl.DataFrame:
    return pl.DataFrame(
        {
            "axis": list(axes),
            "v_peak": peaks[:, 0],
            "v_max": limits[:, 0],
            "v_ratio": peaks[:, 0] / limits[:, 0],
            "a_peak": peaks[:, 1],
            "a_max": limits[:, 1],
            "a_ratio": peaks[:, 1] / limits[:, 1],
            "j_peak": peaks[:, 2],
            "j_max": limits[:, 2],
            "j_ratio": peaks[:, 2] / limits[:, 2],
        }
    )


def utilisation(machine: Machine, setpoints: Any, te: float | None = None, *, at_rest: bool = True) -> pl.DataFrame:
    """Per-axis utilisation of joint setpoints by the finite differences (2.30).

    Parameters
    ----------
    machine : Machine
        Limits V^max, A^max, J^max of Table 2.2.
    setpoints : polars.DataFrame or array_like
        Columns :attr:`Machine.axes` (``X, Y, Z, A, C`` or ``X, Y, Z, B, C``;
        mm, deg), or an (N, 5) array in that order.
    te : float, optional
        Sampling period, s (default: the machine's T_e).
    at_rest : bool
        Take the machine at rest before the first and after the last sample (so
        starting and stopping are checked too).

    Returns
    -------
    polars.DataFrame
        One row per axis: ``axis, v_peak, v_max, v_ratio, a_peak, a_max,
        a_ratio, j_peak, j_max, j_ratio``; peaks and limits in mm/s, mm/s²,
        mm/s³ (linear) or deg/s, deg/s², deg/s³ (rotary); ratios are peak / limit
        (≤ 1 when every sample respects the limit).
    """
    core = _core_of(machine)
    axes = _axes_of(machine)
    if isinstance(setpoints, pl.DataFrame):
        missing = [c for c in axes if c not in setpoints.columns]
        if missing:
            raise ValueError(f"setpoints lack the column(s) {', '.join(missing)}")
        q = setpoints.select(axes).to_numpy().astype(np.float64)
    else:
        q = np.asarray(setpoints, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 5:
        raise ValueError(f"setpoints must have shape (N, 5) [{', '.join(axes)}], got {q.shape}")
    if te is None:
        te = float(getattr(machine, "te", None) or _machine_te(core))
    peaks, limits = _core.axis_utilisation(core, np.ascontiguousarray(q), float(te), at_rest)
    return _table(peaks, limits, axes)


def _machine_te(core: _core.MachineCore) -> float:
    import tomllib

    return float(tomllib.loads(core.to_toml_str())["machine"]["te"])


def _row_label(df: pl.DataFrame, row: int) -> str:
    parts = [f"row {row}"]
    for c in ("block", "line"):
        if c in df.columns and 0 <= row < df.height:
            parts.append(f"{c} {df[c][row]}")
    return ", ".join(parts)


@overload
def plan(
    machine: Machine,
    toolpath: pl.DataFrame,
    feed: float = ...,
    te: float | None = ...,
    *,
    return_report: Literal[False] = ...,
    margin: float = ...,
    interpolation: str = ...,
    tolerance: float | None = ...,
    corner_deg: float | None = ...,
    axis_tolerance_deg: float | None = ...,
    method: str = ...,
    flips: str = ...,
    path_tolerance: float | None = ...,
    axis_gate_deg: float | None = ...,
    clearance: float | None = ...,
    feed_override: float | None = ...,
) -> pl.DataFrame: ...
@overload
def plan(
    machine: Machine,
    toolpath: pl.DataFrame,
    feed: float = ...,
    te: float | None = ...,
    *,
    return_report: Literal[True],
    margin: float = ...,
    interpolation: str = ...,
    tolerance: float | None = ...,
    corner_deg: float | None = ...,
    axis_tolerance_deg: float | None = ...,
    method: str = ...,
    flips: str = ...,
    path_tolerance: float | None = ...,
    axis_gate_deg: float | None = ...,
    clearance: float | None = ...,
    feed_override: float | None = ...,
) -> tuple[pl.DataFrame, PlanReport]: ...
def plan(
    machine: Machine,
    toolpath: pl.DataFrame,
    feed: float = 3.0,
    te: float | None = None,
    *,
    return_report: bool = False,
    margin: float = 0.98,
    interpolation: str = "spline",
    tolerance: float | None = None,
    corner_deg: float | None = None,
    axis_tolerance_deg: float | None = None,
    method: str = "auto",
    flips: str = "error",
    path_tolerance: float | None = None,
    axis_gate_deg: float | None = None,
    clearance: float | None = None,
    feed_override: float | None = None,
) -> pl.DataFrame | tuple[pl.DataFrame, PlanReport]:
    """Plans the setpoints of a G1 tool path.

    Parameters
    ----------
    machine : Machine
    toolpath : polars.DataFrame
        One row per block with columns ``x, y, z`` (C_L, mm, workpiece frame),
        ``i, j, k`` (tool axis, workpiece frame) and optionally ``feed`` (m/min,
        the feed of the move *to* that block; null → ``feed``), ``motion``
        ("feed" | "rapid", the move to that block; default "feed"), ``A, C``
        on an A/C machine or ``B, C`` on a B/C one (deg: a joint program's
        programmed joints, followed with their winding),
        ``block`` and ``line`` (used in error messages). A rapid runs at the
        machine's rapid rates (``rapid`` per axis in the machine file, V^max by
        default: the fastest straight traverse no axis exceeds them on),
        whatever its ``feed``; a change between feed and rapid is an exact stop.
    feed : float
        Feed F_prog for the blocks whose ``feed`` is null (or that have no
        ``feed`` column), m/min. Blocks with a feed keep it.
    te : float, optional
        Sampling period, s (default: the machine's T_e).
    return_report : bool
        Also return a :class:`PlanReport` (cycle time, lower bound, utilisation).
    margin : float
        Planning uses ``margin`` × the axis limits; every sample is verified
        against the full limits.
    interpolation : {"spline", "linear"}
        Geometry between blocks (see the module docstring).
    tolerance : float, optional
        Spline only: max distance from a block's chord, mm (default 5e-3);
        blocks over it stay linear.
    corner_deg : float, optional
        Spline only: turning angle of C_L (or of the tool axis in one block)
        above which a block point is a corner, deg (default 10).
    axis_tolerance_deg : float, optional
        Spline only: max angle of the tool axis from the blocks' interpolation,
        deg (default 0.1).
    method : {"auto", "fir"}
        ``"auto"``: per section, the jerk-limited LP and the FIR candidates,
        the verified one with the fewest samples kept; ``"fir"``: the FIR
        candidates only (faster planning, longer cycles on curved parts).
    flips : {"error", "retract"}
        Where a cutting move cannot stay on one tilt (A or B) sign branch: ``"error"``
        raises :class:`PlanError` naming the block; ``"retract"`` stops,
        retracts along the tool axis by ``clearance``, reorients the table
        clear of the part and re-approaches (samples with motion "retract").
    path_tolerance : float, optional
        Gate on cutting samples: C_L distance from the block chords, mm
        (default 0.01).
    axis_gate_deg : float, optional
        Gate on cutting samples: tool-axis angle from the programmed
        interpolation, deg (default 0.5); also the angle above which a move is
        a flip.
    clearance : float, optional
        Retract distance along the tool axis, mm (default: the machine file's
        ``kinematics.retract_clearance``).
    feed_override : float, optional
        Factor on every feed move's feed (programmed or the default
        ``feed``), as a CNC's feed override: 1.2 runs the cuts at 120 %;
        rapids keep the rapid rate. None: 1.

    Returns
    -------
    polars.DataFrame
        ``t, s, X, Y, Z, A, C, feed, motion`` (``B`` for ``A`` on a B/C
        machine, :attr:`Machine.axes`): time (s), arc length along
        C_L (mm), the joint setpoints (mm, deg), the tool-tip speed (m/min,
        backward difference of s) and the motion ("feed", "rapid",
        "retract"; anything but "feed" is non-cutting, which contour errors
        and searches leave out). Sample k is at t = k·T_e; the first and the
        last samples are at rest.

    Raises
    ------
    PlanError
        A flip on a cutting move (with ``flips="error"``), programmed joints
        out of range or off the tool axis, or a plan that leaves the
        programmed path beyond the tolerance on a cutting move — naming the
        row, block and line.
    ValueError
        Missing columns, fewer than 2 blocks, NaN/inf values, a non-unit tool
        axis, a zero-length path, an unreachable pose — naming the row.
    """
    if not isinstance(toolpath, pl.DataFrame):
        raise TypeError(f"toolpath must be a polars DataFrame, got {type(toolpath).__name__}")
    missing = [c for c in _REQUIRED if c not in toolpath.columns]
    if missing:
        raise ValueError(f"toolpath lacks the column(s) {', '.join(missing)} (needs x, y, z, i, j, k; feed optional)")
    if toolpath.height < 2:
        raise ValueError(f"toolpath needs at least 2 blocks, got {toolpath.height}")
    if not (np.isfinite(feed) and feed > 0):
        raise ValueError(f"feed must be > 0 m/min, got {feed}")
    if feed_override is not None and not (np.isfinite(feed_override) and feed_override > 0):
        raise ValueError(f"feed_override must be a factor > 0, got {feed_override}")
    cl_u = toolpath.select([pl.col(c).cast(pl.Float64) for c in _REQUIRED]).to_numpy()
    bad = ~np.isfinite(cl_u)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(f"toolpath {_row_label(toolpath, int(r))}: column {_REQUIRED[c]} is {cl_u[r, c]!r}")
    if "feed" in toolpath.columns:
        f = toolpath["feed"].cast(pl.Float64)
        f_np = f.fill_null(float("nan")).to_numpy().astype(np.float64)
        nulls = f.is_null().to_numpy()
        bad = ~nulls & ~(np.isfinite(f_np) & (f_np > 0))
        if bad.any():
            r = int(np.argmax(bad))
            raise ValueError(f"toolpath {_row_label(toolpath, r)}: feed must be > 0 m/min, got {f_np[r]!r}")
    else:
        f_np = np.full(toolpath.height, np.nan)
    motion = None
    if "motion" in toolpath.columns:
        mcol = toolpath["motion"].cast(pl.Utf8)
        bad = ~mcol.is_in(["feed", "rapid"]).fill_null(False).to_numpy()
        if bad.any():
            r = int(np.argmax(bad))
            raise ValueError(f'toolpath {_row_label(toolpath, r)}: motion must be "feed" or "rapid", got {mcol[r]!r}')
        motion = np.ascontiguousarray((mcol == "rapid").to_numpy().astype(np.uint8))
    joints = None
    axes = _axes_of(machine)
    tilt = axes[3]
    other = "B" if tilt == "A" else "A"
    if other in toolpath.columns:
        kind = getattr(machine, "kinematics_kind", "")
        raise ValueError(
            f"toolpath {_row_label(toolpath, 0)}: has a joint column {other}, but the {kind} machine has the "
            f"rotary axes {tilt}, C (a program for another machine kind)"
        )
    if tilt in toolpath.columns or "C" in toolpath.columns:
        if not (tilt in toolpath.columns and "C" in toolpath.columns):
            raise ValueError(f"toolpath has only one of the joint columns {tilt}, C (a joint program needs both)")
        joints = toolpath.select([pl.col(tilt).cast(pl.Float64), pl.col("C").cast(pl.Float64)]).to_numpy()
        bad = ~np.isfinite(joints)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise ValueError(f"toolpath {_row_label(toolpath, int(r))}: column {(tilt, 'C')[c]} is {joints[r, c]!r}")
        joints = np.ascontiguousarray(joints)
    if feed_override is not None:
        f_np = np.where(np.isnan(f_np), feed, f_np) * feed_override
        feed = feed * feed_override
    try:
        out = _core.plan(
            _core_of(machine),
            np.ascontiguousarray(cl_u),
            np.ascontiguousarray(f_np),
            float(feed),
            te,
            margin,
            interpolation=interpolation,
            tolerance=tolerance,
            corner_deg=corner_deg,
            axis_tolerance_deg=axis_tolerance_deg,
            method=method,
            motion=motion,
            joints=joints,
            flips=flips,
            path_tolerance=path_tolerance,
            axis_gate_deg=axis_gate_deg,
            clearance=clearance,
        )
    except ValueError as e:
        msg = str(e)
        m = re.match(r"plan refused at sample (\d+): (.*)", msg, re.S)
        if m:
            r = int(m.group(1))
            block, line = _block_line(toolpath, r)
            raise PlanError(f"toolpath {_row_label(toolpath, r)}: {m.group(2)}", r, block, line) from None
        m = re.search(r"sample (\d+)", msg)
        if m:
            raise ValueError(f"toolpath {_row_label(toolpath, int(m.group(1)))}: {msg}") from None
        raise
    q = out["q"]
    df = pl.DataFrame(
        {
            "t": out["t"],
            "s": out["s"],
            "X": q[:, 0],
            "Y": q[:, 1],
            "Z": q[:, 2],
            tilt: q[:, 3],
            "C": q[:, 4],
            "feed": out["feed"],
            "motion": pl.Series(np.array(MOTIONS)[out["motion"]], dtype=pl.Utf8),
        }
    )
    _check_travel(machine, df)
    if not return_report:
        return df
    report = PlanReport(
        n_samples=int(out["n_samples"]),
        te=float(out["te"]),
        cycle_time=float(out["cycle_time"]),
        lower_bound_time=float(out["lower_bound_time"]),
        filter_time=float(out["filter_time"]),
        iterations=int(out["iterations"]),
        path_length=float(out["path_length"]),
        stops=int(out["stops"]),
        utilisation=_table(out["peaks"], out["limits"], axes),
        interpolation=str(out["interpolation"]),
        max_deviation=float(out["max_deviation"]),
        max_axis_deviation=float(out["max_axis_deviation"]),
        linear_segments=int(out["linear_segments"]),
        corners=int(out["corners"]),
        sections=int(out["sections"]),
        lp_sections=int(out["lp_sections"]),
        cutting_deviation=_deviation(toolpath, out, "cutting"),
        non_cutting_deviation=_deviation(toolpath, out, "non_cutting"),
        retracts=int(out["retracts"]),
        rotary_moves=int(out["rotary_moves"]),
    )
    return df, report


def _block_line(df: pl.DataFrame, row: int | None) -> tuple[int | None, int | None]:
    if row is None or not (0 <= row < df.height):
        return None, None
    block = int(df["block"][row]) if "block" in df.columns else None
    line = int(df["line"][row]) if "line" in df.columns else None
    return block, line


def _deviation(df: pl.DataFrame, out: dict, kind: str) -> dict:
    d: dict[str, Any] = {}
    for what, unit in (("cl", "mm"), ("axis", "deg")):
        row = out[f"{kind}_{what}_row"]
        d[f"{what}_{unit}"] = float(out[f"{kind}_{what}_deviation"])
        d[f"{what}_row"] = None if row is None else int(row)
        d[f"{what}_block"], d[f"{what}_line"] = _block_line(df, d[f"{what}_row"])
    return d


def _check_travel(machine, setpoints: pl.DataFrame) -> None:
    """Refuse setpoints outside the X/Y/Z travel of the machine file
    (``kinematics.x_range`` ...; absent: not checked), with the numbers."""
    data = getattr(machine, "data", None)
    kin = data.get("kinematics", {}) if isinstance(data, dict) else {}
    for ax in "XYZ":
        r = kin.get(f"{ax.lower()}_range")
        if r is None or setpoints.height == 0:
            continue
        v = setpoints[ax].to_numpy()
        bad = (v < r[0] - 1e-9) | (v > r[1] + 1e-9)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"setpoint {i} (t = {float(setpoints['t'][i]):.3f} s): {ax} = {v[i]:.3f} mm leaves the travel "
                f"[{r[0]:g}, {r[1]:g}] mm of the machine (the plan spans {ax} {v.min():.3f} .. {v.max():.3f} mm); "
                "check the part's position (workpiece origin) and units"
            )
