"""Identification of an axis's linear models from the nonlinear drive (thesis Ch.3 §1.2).

The procedure of §1.2: excite the velocity loop of the nonlinear model with a
step of half V^max, sample it at Te, fit a discrete ARX model (third order, as
(3.1)), combine it with the integrator (3.2) into the position open loop (3.3),
and take K^P,max from the stability criterion (2.28) on that loop (2.39).

The experiment runs on the thesis's nonlinear model, whose only nonlinearity
is friction (Ch.2 §1: "only the nonlinear friction characteristic is taken
into account"; current limits are constraints (2.33)-(2.36) checked on the
responses, not a saturation inside the model). So the clamp of the current
reference to f(V_m)/K_t that this project's drive applies by default is off
during the step unless ``saturate_current=True``: K^P,max is a small-signal
property, and a step that drives the clamp would identify the saturation, not
the loop.

:func:`fit_axis` is the same question asked of a real machine: its drive
parameters are fitted to measured traces (velocity-loop steps, a
constant-velocity sweep; :mod:`oga_rs.drive_fit`), an optional position-loop
trace validates them (Fig 2.3), and :func:`identify_axis` on the identified
drive gives K^P,max and the gain ranges for its machine file
(:mod:`oga_rs.identification_report`, ``oga identify``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import polars as pl

from . import data, linear
from .constraints import kf_max
from .drive_fit import (
    FrictionFit,
    LoopFit,
    fit_friction,
    fit_velocity_loop,
    steady_points,
    velocity_command_response,
)
from .machine import Machine
from .machine_text import replace_values
from .simulation import simulate, velocity_step_response
from .traces import Trace, read_trace

__all__ = ["AxisFit", "AxisModel", "Validation", "fit_axis", "identify_axis"]


class AxisModel(NamedTuple):
    """The identified loops of one axis (Ch.3 §1.2).

    Attributes
    ----------
    axis : str
        The axis.
    te : float
        Sampling period, s.
    amplitude : float
        Velocity step amplitude, m/min (rotary rpm).
    velocity_num, velocity_den : numpy.ndarray
        Velocity loop V/U (3.1), coefficients in q⁻¹ (unitless: V per unit U).
    position_num, position_den : numpy.ndarray
        Position open loop (3.3): the velocity loop with the integrator te/(1 − q⁻¹).
    kp_max : oga_rs.linear.MaxGain
        K^P,max of (2.39) on the position open loop, m/min/mm (rotary rad/min/mrad).
    """

    axis: str
    te: float
    amplitude: float
    velocity_num: np.ndarray
    velocity_den: np.ndarray
    position_num: np.ndarray
    position_den: np.ndarray
    kp_max: linear.MaxGain


def identify_axis(
    machine: Machine,
    axis: str,
    *,
    te: float | None = None,
    amplitude: float | None = None,
    duration: float = 0.3,
    na: int = 3,
    nb: int = 2,
    gm_db: float = 15.0,
    pm_deg: float = 70.0,
    step: float = 0.1,
    saturate_current: bool = False,
) -> AxisModel:
    """Identify the velocity loop and position open loop of ``axis``.

    ``amplitude`` defaults to half of V^max (m/min or rpm), ``te`` to the
    machine's position-loop period. The step record is padded with rest
    samples before t = 0 so that the ARX regressors see the step itself.
    Friction (A.9) is on; ``saturate_current`` clamps the current reference
    during the step (off by default, see the module docstring).

    Parameters
    ----------
    machine : Machine
        The machine (its drive model).
    axis : str
        The axis.
    te : float, optional
        Sampling period, s.
    amplitude : float, optional
        Velocity step, m/min (rotary rpm).
    duration : float
        Length of the step record, s.
    na, nb : int
        ARX orders (3.1): na = 3, nb = 2.
    gm_db : float
        Required gain margin of (2.28), dB.
    pm_deg : float
        Required phase margin of (2.28), deg.
    step : float
        Grid step of K^P, m/min/mm.
    saturate_current : bool
        Clamp the current reference during the step.

    Returns
    -------
    AxisModel
        The velocity loop, the position open loop and K^P,max.
    """
    te = machine.te if te is None else float(te)
    amp = 0.5 * machine.axis(axis)["limits"]["v_max"] if amplitude is None else float(amplitude)
    y = velocity_step_response(machine, axis, amp, te, duration, saturate_current=saturate_current) / amp
    pad = max(na, nb) + 1
    u = np.concatenate([np.zeros(pad), np.ones_like(y)])
    yy = np.concatenate([np.zeros(pad), y])
    num, den = linear.identify_arx(u, yy, na, nb, 1)
    pnum, pden = linear.with_integrator(num, den, te)
    kmax = linear.max_gain(pnum, pden, te, gm_db=gm_db, pm_deg=pm_deg, step=step)
    return AxisModel(axis, te, float(amp), num, den, pnum, pden, kmax)


# ---------------------------------------------------------------- from measured traces

TraceSource = str | os.PathLike[str] | pl.DataFrame

#: Fewest samples a step record needs after its last command change.
MIN_SETTLE_SAMPLES = 20
#: Shortest time a step record needs after its last command change, s.
MIN_SETTLE_TIME = 0.02
#: A measured current at this fraction of f(V_m)/K_t (2.36) counts as saturated.
SATURATION_FRACTION = 0.98


class Validation(NamedTuple):
    """Tracking error of the identified model against a measured position-loop trace (Fig 2.3).

    Attributes
    ----------
    trace : Trace
        The measured trace (``setpoint``, ``position``).
    kp : float
        K^P of the measurement, m/min/mm (rotary rad/min/mrad).
    kf : float
        K^F of the measurement, unitless.
    measured_error, model_error, base_error : numpy.ndarray
        Tracking error setpoint − position: measured, simulated with the
        identified machine, simulated with the base machine (mm or deg).
    rms_diff : float
        RMS of model − measured tracking error, µm (rotary mdeg).
    rms_measured : float
        RMS of the measured tracking error, µm (rotary mdeg).
    rms_diff_base : float
        RMS of base model − measured tracking error, µm (rotary mdeg).
    """

    trace: Trace
    kp: float
    kf: float
    measured_error: np.ndarray
    model_error: np.ndarray
    base_error: np.ndarray
    rms_diff: float
    rms_measured: float
    rms_diff_base: float


@dataclass
class AxisFit:
    """An axis identified from measured traces (:func:`fit_axis`).

    Attributes
    ----------
    axis : str
        The axis.
    base : Machine
        The base machine (start values; everything not identified).
    base_text : str
        The base machine's TOML text (with its comments when it came from a file).
    machine : Machine
        The base machine with the identified values (parsed from ``text``).
    text : str
        The base TOML text with the identified values and their notes, what
        :func:`oga_rs.identification_report.write_machine_file` writes.
    values : dict of str to float or list of float
        Identified values by dotted machine-file path, in the file's units.
    notes : dict of str to str
        Per identified path: from which file and with which fit error.
    loop : LoopFit
        The velocity-loop fit.
    friction : FrictionFit or None
        The friction fit (None without a sweep).
    steps : list of Trace
        The step records.
    sweep : Trace or None
        The constant-velocity sweep.
    validation : Validation or None
        The position-loop validation.
    kp_max : oga_rs.linear.MaxGain
        K^P,max (2.39) of the identified loop (3.3), m/min/mm (rotary rad/min/mrad).
    kp_range, kf_range : tuple of float
        Admissible ranges of Table 3.1's kind (K^P m/min/mm, K^F unitless).
    kf_identified : bool
        Whether K^F,max was computed (needs a position-loop trace).
    """

    axis: str
    base: Machine
    base_text: str
    machine: Machine
    text: str
    values: dict[str, float | list[float]]
    notes: dict[str, str]
    loop: LoopFit
    friction: FrictionFit | None
    steps: list[Trace]
    sweep: Trace | None
    validation: Validation | None
    kp_max: linear.MaxGain
    kp_range: tuple[float, float]
    kf_range: tuple[float, float]
    kf_identified: bool = False
    sources: dict[str, list[str]] = field(default_factory=dict)


def _base_machine(machine: Machine | str | os.PathLike[str]) -> tuple[Machine, str]:
    """The base machine and the TOML text to edit (the file's, comments kept)."""
    if not isinstance(machine, Machine):
        path = data.resolve_machine(machine)
        return Machine.from_toml(path), Path(path).read_text(encoding="utf-8")
    candidates = []
    if machine.source:
        candidates.append(Path(machine.source))
        stem = machine.source.split(" ")[0]
        if stem in data.machines():
            candidates.append(data.machine_path(stem))
    for c in candidates:
        if c.is_file():
            text = c.read_text(encoding="utf-8")
            try:
                if Machine.from_toml_text(text) == machine:
                    return machine, text
            except ValueError:
                pass
    return machine, machine._core.to_toml_str()


def _current_limit(machine: Machine, axis: str, v: np.ndarray) -> np.ndarray:
    """f(V_m)/K_t of (2.36) at axis velocity ``v`` (m/min or rpm), A."""
    a = machine.axis(axis)
    tr = a["mechanics"]["transmission"]
    rpm = np.abs(v) * (tr if a["kind"] == "rotary" else 1000.0 / tr)
    table = np.asarray(a["current_limit"]["torque_speed"], dtype=np.float64)
    return np.interp(rpm, table[:, 0], table[:, 1]) / a["motor"]["kt"]


def _check_not_saturated(machine: Machine, axis: str, trace: Trace, rows: slice | None = None) -> None:
    if not trace.has("current"):
        return
    i = trace.columns["current"]
    lim = _current_limit(machine, axis, trace.columns["velocity"])
    over = np.abs(i) >= SATURATION_FRACTION * lim
    if rows is not None:
        mask = np.zeros_like(over)
        mask[rows] = True
        over &= mask
    hit = np.flatnonzero(over)
    if hit.size:
        k = int(hit[0])
        raise ValueError(
            f"{trace.name}: column `current` at row {k}: {i[k]:.4g} A is at the current limit f(V_m)/K_t = {lim[k]:.4g} A "
            "(2.36): the record is saturated; repeat it with a smaller step"
        )


def _check_command(machine: Machine, axis: str, trace: Trace) -> None:
    cmd = trace.columns["command"]
    v_max = machine.axis(axis)["limits"]["v_max"]
    over = np.flatnonzero(np.abs(cmd) > v_max * (1 + 1e-9))
    if over.size:
        k = int(over[0])
        raise ValueError(f"{trace.name}: column `command` at row {k}: {cmd[k]:.6g} exceeds V^max = {v_max:g}")


def _label(source, default: str) -> str | None:
    return default if isinstance(source, pl.DataFrame) else None


def _check_model_not_saturated(machine: Machine, axis: str, records: Sequence[Trace], loop: LoopFit) -> None:
    """Refuse a record whose fitted response differs with and without the current clamp (2.36).

    A drive's actual current lags its clamped reference, so a measured current
    may stay below the limit while the loop saturated; the fitted model tells."""
    for rec, mod in zip(records, loop.model):
        free = velocity_command_response(machine, axis, rec.te, rec.columns["command"], saturate_current=False)
        amp = float(np.max(np.abs(rec.columns["command"])))
        off = np.flatnonzero(np.abs(free["velocity"] - mod["velocity"]) > 1e-9 * amp)
        if off.size:
            k = int(off[0])
            raise ValueError(
                f"{rec.name}: row {k}: the fitted model's current reference reaches the current limit "
                "f(V_m)/K_t (2.36) in this record: it is saturated; repeat it with a smaller step"
            )


def _read_step(source, axis, machine, columns, units, label) -> Trace:
    rotary = machine.axis(axis)["kind"] == "rotary"
    tr = read_trace(
        source, ("t", "command", "velocity"), ("current",), rotary=rotary, columns=columns, units=units, name=label
    )
    cmd = tr.columns["command"]
    if cmd[0] != 0.0:
        raise ValueError(
            f"{tr.name}: column `command` at row 0: a step record must start at rest (command 0), got {cmd[0]:.6g}"
        )
    changes = np.flatnonzero(np.diff(cmd) != 0.0)
    if changes.size == 0:
        raise ValueError(f"{tr.name}: column `command` never changes: no step in the record")
    first = int(changes[0]) + 1
    rest = float(np.mean(tr.columns["velocity"][:first]))
    amp = float(np.max(np.abs(cmd)))
    if abs(rest) > 0.05 * amp:
        raise ValueError(
            f"{tr.name}: column `velocity` in rows 0-{first - 1}: the axis is not at rest before the step "
            f"(mean {rest:.4g}, more than 5 % of the step {amp:.4g})"
        )
    last = int(changes[-1]) + 1
    after = tr.n - last
    need = max(MIN_SETTLE_SAMPLES, int(np.ceil(MIN_SETTLE_TIME / tr.te)))
    if after < need:
        raise ValueError(
            f"{tr.name}: too short: {after} samples after the command change at row {last}, "
            f"needs at least {need} ({need * tr.te * 1e3:g} ms) for the loop to settle"
        )
    _check_command(machine, axis, tr)
    _check_not_saturated(machine, axis, tr)
    return tr


def _reference_setpoints(source: TraceSource, axis: str) -> tuple[pl.DataFrame, str]:
    """Setpoints for K^F,max: ``t`` and the axis column (other axes are not simulated)."""
    if isinstance(source, pl.DataFrame):
        df, name = source, "kf setpoints"
    else:
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"setpoint file not found: {path}")
        df = pl.read_parquet(path) if path.suffix.lower() == ".parquet" else pl.read_csv(path)
        name = path.name
    for c in ("t", axis):
        if c not in df.columns:
            raise ValueError(f"{name}: lacks column `{c}` (K^F,max needs the setpoints `t` and `{axis}`)")
    return df, name


def _fmt_pct(x: float) -> str:
    return f"{100.0 * x:.3g} %"


def fit_axis(
    steps: TraceSource | Sequence[TraceSource],
    sweep: TraceSource | None = None,
    validation: TraceSource | None = None,
    *,
    machine: Machine | str | os.PathLike[str],
    axis: str,
    kp: float | None = None,
    kf: float | None = None,
    columns: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
    delays: Sequence[int] | None = None,
    kf_setpoints: TraceSource | None = None,
    kf_step: float = 0.01,
    kf_limit: float = 3.0,
) -> AxisFit:
    """Identify one axis's drive from measured traces and derive its gain ranges.

    (a) Velocity-loop step records (position loop open; one or several
    amplitudes, both directions): velocity-PI gain and integral time,
    current-PI gain and speed-feedback dead time, fitted to the package's
    drive model (:func:`oga_rs.drive_fit.fit_velocity_loop`). (b) A
    constant-velocity sweep: the friction law (A.9) and a constant load
    current from the steady currents (:func:`oga_rs.drive_fit.fit_friction`),
    fitted first so that the step fit sees the identified friction. (c) A
    position-loop trace with known K^P, K^F: the tracking error of the
    identified model against the measured one (the validation of Fig 2.3).
    (d) K^P,max (2.39) of the identified loop by the Ch.3 §1.2 procedure
    (:func:`identify_axis`, conditions of (2.28) on (3.3)), and the admissible
    ranges of Table 3.1's kind: K^P in [base lower bound, K^P,max], K^F in
    [0, K^F,max (2.43)] on the validation trace's setpoints (without one the
    base K^F range is kept).

    Parameters
    ----------
    steps : path, DataFrame or sequence of them
        Step records: ``t`` (s), ``command`` and ``velocity`` (m/min, rotary
        rpm), optionally ``current`` (A); one sampling period, a multiple of the
        velocity-loop period; each starts at rest.
    sweep : path or DataFrame, optional
        Sweep: ``t``, ``command``, ``velocity``, ``current``; plateaus of
        constant command at several speeds in both directions.
    validation : path or DataFrame, optional
        Position-loop trace: ``t``, ``setpoint`` and ``position`` (mm, rotary deg).
    machine : Machine or path or bundled name
        The base machine.
    axis : str
        The axis identified.
    kp : float, optional
        K^P of the validation trace, m/min/mm (rotary rad/min/mrad).
    kf : float, optional
        K^F of the validation trace, unitless.
    columns : mapping of str to str, optional
        Canonical column -> header name (see :func:`oga_rs.traces.read_trace`).
    units : mapping of str to str, optional
        Canonical column -> unit for headers without one.
    delays : sequence of int, optional
        Speed-feedback dead times tried, velocity-loop periods (default 0..16).
    kf_setpoints : path or DataFrame, optional
        Reference trajectory for K^F,max (2.43): setpoints as :func:`oga_rs.plan`
        writes them (``t`` s and the axis column, mm or deg; ``.parquet`` or
        ``.csv``). Default: the validation trace's setpoints.
    kf_step : float
        Grid step of K^F,max, unitless.
    kf_limit : float
        Largest K^F tried for K^F,max, unitless; when no constraint binds up to
        it, the base file's K^F range is kept.

    Returns
    -------
    AxisFit
        The identified machine, values with notes, fits, validation, K^P,max
        and ranges.

    Raises
    ------
    ValueError
        Bad input, naming the file, column and row: missing columns, values
        that are not finite, time not increasing or not uniform, a record not
        starting at rest, too short, over V^max or at the current limit.
    """
    base, base_text = _base_machine(machine)
    if axis not in base.axes:
        raise ValueError(f"unknown axis name {axis!r} (expected one of {', '.join(base.axes)})")
    rotary = base.axis(axis)["kind"] == "rotary"
    if isinstance(steps, (str, os.PathLike, pl.DataFrame)):
        steps = [steps]
    # The K^F,max trajectory is checked before the fits run.
    kf_reference = None if kf_setpoints is None else _reference_setpoints(kf_setpoints, axis)
    reference: pl.DataFrame | None = None
    ref_name = ""
    step_traces = [_read_step(s, axis, base, columns, units, _label(s, f"step {k}")) for k, s in enumerate(steps)]
    if not step_traces:
        raise ValueError("fit_axis needs at least one step record")
    values: dict[str, float | list[float]] = {}
    notes: dict[str, str] = {}
    sources: dict[str, list[str]] = {"steps": [t.name for t in step_traces]}
    p = f"axes.{axis}"

    # Every input is read and checked before the fits run.
    sweep_trace = None
    if sweep is not None:
        sweep_trace = read_trace(
            sweep,
            ("t", "command", "velocity", "current"),
            rotary=rotary,
            columns=columns,
            units=units,
            name=_label(sweep, "sweep"),
        )
        _check_command(base, axis, sweep_trace)
    vt = None
    if validation is not None:
        if kp is None or kf is None:
            raise ValueError("a validation trace needs the K^P and K^F it was measured with (kp=, kf=)")
        vt = read_trace(
            validation,
            ("t", "setpoint", "position"),
            rotary=rotary,
            columns=columns,
            units=units,
            name=_label(validation, "validation"),
        )
        tv = float(base.data["machine"]["velocity_loop_period"])
        if abs(vt.te / tv - round(vt.te / tv)) > 1e-6 or round(vt.te / tv) < 1:
            raise ValueError(
                f"{vt.name}: sampling period {vt.te:g} s is not a multiple of the velocity-loop period {tv:g} s"
            )
        if abs(vt.columns["position"][0] - vt.columns["setpoint"][0]) > 1e-3:
            raise ValueError(f"{vt.name}: row 0: the position-loop trace must start at rest on its setpoint")

    friction = None
    work = base
    if sweep_trace is not None:
        v, i, windows = steady_points(sweep_trace)
        for w0, w1 in windows:
            _check_not_saturated(base, axis, sweep_trace, slice(w0, w1))
        friction = fit_friction(v, i, name=sweep_trace.name)
        sources["sweep"] = [sweep_trace.name]
        fvals = {
            f"{p}.friction.a": friction.a,
            f"{p}.friction.b": friction.b,
            f"{p}.friction.c": friction.c,
            f"{p}.friction.d": friction.d,
            f"{p}.friction.i0": friction.i0,
            f"{p}.mechanics.gravity_current": friction.gravity_current,
        }
        try:
            work = base.with_values(fvals)
        except ValueError as e:
            raise ValueError(f"{sweep_trace.name}: the fitted friction law is not admissible ({e})") from None
        values.update(fvals)
        note = (
            f"identified by oga identify from {sweep_trace.name} ({v.size} steady speeds, fit RMS {friction.rms:.3g} A)"
        )
        for k in fvals:
            notes[k] = note
        notes[f"{p}.friction.i0"] = note.replace("identified", "identified as a + c (the law at V = 0±)", 1)

    loop = fit_velocity_loop(work, axis, step_traces, delays=delays)
    lvals = {
        f"{p}.velocity_pi.kp": loop.kp,
        f"{p}.velocity_pi.ti": loop.ti,
        f"{p}.velocity_pi.feedback_delay": loop.feedback_delay,
        f"{p}.current_pi.kp": loop.current_kp,
    }
    fitted = work.with_values(lvals)
    values.update(lvals)
    _check_model_not_saturated(fitted, axis, step_traces, loop)
    if vt is not None:
        sources["validation"] = [vt.name]
    worst_v = max(loop.velocity_rms)
    cur = [c for c in loop.current_rms if c is not None]
    fit_txt = f"velocity RMS {_fmt_pct(worst_v)} of the step" + (
        f", current RMS {_fmt_pct(max(cur))} of the peak" if cur else ""
    )
    note = f"identified by oga identify from {', '.join(sources['steps'])} ({len(step_traces)} steps, worst {fit_txt})"
    for k in lvals:
        notes[k] = note

    val = None
    if vt is not None and kp is not None and kf is not None:  # a trace comes with both (checked when read)
        frame = pl.DataFrame({"t": vt.t - vt.t[0], **{a: np.zeros(vt.n) for a in base.axes}}).with_columns(
            pl.Series(axis, vt.columns["setpoint"])
        )
        sims = [
            simulate(m, frame, kp={axis: float(kp)}, kf={axis: float(kf)}, axes=(axis,))[f"{axis}_err"].to_numpy()
            for m in (fitted, base)
        ]
        meas = vt.columns["setpoint"] - vt.columns["position"]

        def rms(x):
            return float(np.sqrt(np.mean(x**2)) * 1000.0)

        val = Validation(
            vt, float(kp), float(kf), meas, sims[0], sims[1], rms(sims[0] - meas), rms(meas), rms(sims[1] - meas)
        )

    model = identify_axis(fitted, axis)
    kmax = model.kp_max
    lo = min(base.kp_range(axis)[0], kmax.k_max)
    # k_max is a multiple of the 0.1 grid: rounded, the file reads 3.4, not 3.4000000000000004.
    kp_range = (float(lo), round(float(kmax.k_max), 10))
    values[f"{p}.gains.kp_range"] = [kp_range[0], kp_range[1]]
    unit = "rad/min/mrad" if rotary else "m/min/mm"
    notes[f"{p}.gains.kp_range"] = (
        f"upper bound: K^P,max (2.39) of the identified loop, GM >= 15 dB and PM >= 70 deg (2.28) on (3.3) "
        f"(exact {kmax.k_exact:.3f} {unit}, {kmax.binding} binding); lower bound from the base file"
    )
    kf_range = base.kf_range(axis)
    kf_done = False
    text = replace_values(base_text, values, notes)
    identified = Machine.from_toml_text(text, source=f"{base.source} (identified {axis})")
    if kf_reference is not None:
        reference, ref_name = kf_reference
    elif val is not None:
        reference, ref_name = frame, val.trace.name
    if reference is not None:
        kfm, table = kf_max(identified, reference, axis, kf_step=kf_step, kf_limit=kf_limit)
        if table["binding"].is_null().all():
            notes[f"{p}.gains.kp_range"] += (
                f"; K^F range kept from the base file: no constraint binds up to K^F = {kf_limit:g} "
                f"on the setpoints of {ref_name} (K^F,max (2.43) needs a more demanding trajectory)"
            )
        else:
            kf_range = (0.0, float(kfm))
            kf_done = True
            values[f"{p}.gains.kf_range"] = [0.0, float(kfm)]
            notes[f"{p}.gains.kf_range"] = (
                f"upper bound: K^F,max (2.43) of the identified axis on the setpoints of {ref_name}, "
                "K^P in the range above"
            )
        text = replace_values(base_text, values, notes)
        identified = Machine.from_toml_text(text, source=f"{base.source} (identified {axis})")
        sources["kf_setpoints"] = [ref_name]
    return AxisFit(
        axis=axis,
        base=base,
        base_text=base_text,
        machine=identified,
        text=text,
        values=values,
        notes=notes,
        loop=loop,
        friction=friction,
        steps=step_traces,
        sweep=sweep_trace,
        validation=val,
        kp_max=kmax,
        kp_range=kp_range,
        kf_range=kf_range,
        kf_identified=kf_done,
        sources=sources,
    )
