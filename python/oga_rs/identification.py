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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import linear
from .machine import Machine
from .simulation import velocity_step_response

__all__ = ["AxisModel", "identify_axis"]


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
