"""Simulated "measured" traces of one axis, for validating the identification without a machine.

The three experiments of :func:`oga_rs.identification.fit_axis` are run on a
known machine's drive model and written as a servo trace tool would record
them (tables with units in the headers), with a seeded noise model at level
``p`` (a fraction, e.g. 0.01):

* encoder quantisation of the position (0.1 µm linear, 0.0001 deg rotary;
  on when ``p > 0``), the velocity being the difference of the quantised
  positions over one sample;
* velocity noise, Gaussian with σ = p · (largest |command| of the record);
* current noise, Gaussian with σ = p · (largest |current| of the record).

Step records are sampled at two velocity-loop periods, the sweep at 1 ms, the
position-loop trace at the machine's T_e.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

import numpy as np
import polars as pl

from . import data
from .drive_fit import velocity_command_response
from .machine import AXES, Machine
from .simulation import simulate

__all__ = ["ENCODER_RESOLUTION", "MeasuredTraces", "measured_traces", "step_command", "sweep_command"]

#: Encoder resolution of the simulated measurement: (linear mm, rotary deg).
ENCODER_RESOLUTION = (1e-4, 1e-4)

#: Step amplitudes as fractions of V^max (2 and 5 m/min on a 30 m/min axis).
STEP_FRACTIONS = (1.0 / 15.0, 1.0 / 6.0)
#: Sweep speeds as fractions of V^max, each in both directions.
SWEEP_FRACTIONS = (0.01, 0.02, 0.04, 0.07, 0.1, 0.17, 0.27, 0.4, 0.6, 0.83)


def step_command(amplitude: float, te: float, rest: float = 0.002, hold: float = 0.08) -> np.ndarray:
    """A velocity step command: ``rest`` s at 0, then ``amplitude`` for ``hold`` s.

    Parameters
    ----------
    amplitude : float
        Step, m/min (rotary rpm).
    te : float
        Sampling period, s.
    rest : float
        Time at rest before the step, s.
    hold : float
        Time at the step value, s.

    Returns
    -------
    numpy.ndarray
        Commands, m/min (rotary rpm), one per sample.
    """
    n0 = int(round(rest / te))
    n1 = int(round(hold / te))
    return np.concatenate([np.zeros(n0), np.full(n1, float(amplitude))])


def sweep_command(speeds: Sequence[float], te: float, plateau: float = 0.25, ramp: float = 0.05) -> np.ndarray:
    """A constant-velocity sweep: each speed held ``plateau`` s, linear ramps of ``ramp`` s between.

    Parameters
    ----------
    speeds : sequence of float
        Positive speeds, m/min (rotary rpm); run ascending forwards, back to
        rest, then ascending backwards and back to rest.
    te : float
        Sampling period, s.
    plateau : float
        Time per speed, s.
    ramp : float
        Time of each ramp between two speeds, s (keeps the current small).

    Returns
    -------
    numpy.ndarray
        Commands, m/min (rotary rpm).
    """
    n = int(round(plateau / te))
    nr = max(1, int(round(ramp / te)))
    up = sorted(float(v) for v in speeds)
    seq = [0.0, *up, 0.0, *(-v for v in up), 0.0]
    parts = [np.zeros(int(round(0.01 / te)))]
    for a, b in zip(seq[:-1], seq[1:]):
        parts.append(a + (b - a) * np.arange(1, nr + 1) / nr)
        parts.append(np.full(n if b != 0.0 else nr, b))
    return np.concatenate(parts)


def _noisy(machine, axis, te, command, p, rng) -> pl.DataFrame:
    rotary = machine.axis(axis)["kind"] == "rotary"
    r = velocity_command_response(machine, axis, te, command)
    x, v, i = r["position"], r["velocity"], r["current"]
    if p > 0:
        q = ENCODER_RESOLUTION[1 if rotary else 0]
        x = np.round(x / q) * q
        per_s = 60.0 / 360.0 if rotary else 60.0 / 1000.0  # units/s -> m/min or rpm
        v = np.concatenate([[0.0], np.diff(x) / te * per_s])
        v = v + rng.normal(0.0, p * float(np.max(np.abs(command))), v.size)
        i = i + rng.normal(0.0, p * float(np.max(np.abs(i))), i.size)
    vu, xu = ("rpm", "deg") if rotary else ("m/min", "mm")
    return pl.DataFrame(
        {
            "t[s]": np.arange(command.size) * te,
            f"command[{vu}]": command,
            f"velocity[{vu}]": v,
            "current[A]": i,
            f"position[{xu}]": x,
        }
    )


class MeasuredTraces(TypedDict):
    """The simulated identification experiments of :func:`measured_traces`.

    Attributes
    ----------
    steps : list of polars.DataFrame
        Velocity steps (amplitudes of :data:`STEP_FRACTIONS` × V^max, both
        directions; columns ``t[s]``, ``command[m/min]``, ``velocity[m/min]``,
        ``current[A]``, ``position[mm]``, rotary rpm and deg).
    sweep : polars.DataFrame
        The constant-velocity sweep, same columns.
    validation : polars.DataFrame
        Position-loop trace ``t[s]``, ``setpoint[mm]``, ``position[mm]`` (rotary deg).
    kp : float
        K^P of that trace, m/min/mm (rotary rad/min/mrad).
    kf : float
        K^F of that trace, unitless.
    """

    steps: list[pl.DataFrame]
    sweep: pl.DataFrame
    validation: pl.DataFrame
    kp: float
    kf: float


def measured_traces(
    machine: Machine,
    axis: str,
    *,
    noise: float = 0.01,
    seed: int = 0,
    kp: float | None = None,
    kf: float = 1.0,
) -> MeasuredTraces:
    """Simulate the identification experiments on ``machine`` and add measurement noise.

    Parameters
    ----------
    machine : Machine
        The "true" machine.
    axis : str
        The axis.
    noise : float
        Noise level p (fraction; 0 = exact samples, no quantisation).
    seed : int
        Seed of the noise generator.
    kp : float, optional
        K^P of the position-loop trace (default: the axis's nominal), m/min/mm
        (rotary rad/min/mrad).
    kf : float
        K^F of the position-loop trace, unitless.

    Returns
    -------
    MeasuredTraces
        ``steps``, ``sweep`` and ``validation`` traces (columns in
        :class:`MeasuredTraces`), the validation trace on the bundled demo
        setpoints of the axis; ``kp``, ``kf`` of that trace.
    """
    rng = np.random.default_rng(seed)
    v_max = machine.axis(axis)["limits"]["v_max"]
    tv = machine.data["machine"]["velocity_loop_period"]
    steps = [
        _noisy(machine, axis, 2 * tv, step_command(sign * f * v_max, 2 * tv), noise, rng)
        for f in STEP_FRACTIONS
        for sign in (1.0, -1.0)
    ]
    sweep = _noisy(machine, axis, 0.001, sweep_command([f * v_max for f in SWEEP_FRACTIONS], 0.001), noise, rng)
    setpoints = pl.read_parquet(data.setpoints_path("demo_yza"))
    kp = float(machine.axis(axis)["gains"]["kp_nominal"] if kp is None else kp)
    # the bundled setpoints are the Mikron's (A/C): column 3 is the tilt axis
    frame = setpoints.select(["t", *AXES]).rename({"A": machine.tilt_axis} if machine.tilt_axis != "A" else {})
    resp = simulate(machine, frame, kp={axis: kp}, kf={axis: float(kf)}, axes=(axis,))
    x = resp[axis].to_numpy()
    rotary = machine.axis(axis)["kind"] == "rotary"
    if noise > 0:
        q = ENCODER_RESOLUTION[1 if rotary else 0]
        x = np.round(x / q) * q
    xu = "deg" if rotary else "mm"
    validation = pl.DataFrame(
        {"t[s]": frame["t"].to_numpy(), f"setpoint[{xu}]": frame[axis].to_numpy(), f"position[{xu}]": x}
    )
    return {"steps": steps, "sweep": sweep, "validation": validation, "kp": kp, "kf": float(kf)}
