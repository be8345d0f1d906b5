"""Linear discrete-time analysis of an axis loop (thesis Ch.3 §1.2).

ARX identification, the series with the position integrator (3.2), step and
frequency responses, gain/phase margins, Black–Nichols data, and the
stability-limited gain K^P,max of (2.28)/(2.39) (Table 3.1).

Conventions
-----------
* Polynomials are coefficient arrays in the backward shift q⁻¹: ``p[i]``
  multiplies q⁻ⁱ. A transfer function is ``(num, den)`` with ``den[0] != 0``
  (``den[0] == 0`` is improper and rejected).
* ``dt`` is the sampling period in s; frequencies ``w`` are in rad/s
  (z = exp(j·w·dt), Nyquist at π/dt).
* K^P is in m/min/mm (rotary: rad/min/mrad); ``scale = 1000/60`` turns it into
  the loop gain in 1/s.

Margins are exact (crossovers are real roots of polynomials in cos θ, the
Nyquist frequency is tested explicitly), not read off a frequency grid.
Open loops with a pole outside the unit circle are rejected, except poles
within 1e-3 of z = 1, taken as the integrator (3.2): the published (3.3) has
its integrator pole at z ≈ 1.00037 only because its coefficients are rounded.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from . import _core
from ._docstrings import Shared

__all__ = [
    "Margins",
    "MaxGain",
    "closed_loop_stable",
    "force_integrator",
    "freqresp",
    "frequencies",
    "identify_arx",
    "impulse_response",
    "is_stable",
    "lsim",
    "margin",
    "max_gain",
    "nichols",
    "poles",
    "polymul",
    "series",
    "step_response",
    "with_integrator",
]

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]

#: K^P in m/min/mm → loop gain in 1/s.
KP_SCALE = 1000.0 / 60.0

#: Parameter descriptions shared by the functions below (``%(tf)s`` etc. in their docstrings).
_DOCS = Shared(
    tf="""
        num : array_like
            Numerator coefficients in q⁻¹ (``num[i]`` multiplies q⁻ⁱ).
        den : array_like
            Denominator coefficients in q⁻¹, ``den[0] != 0``.
    """,
    dt="""
        dt : float
            Sampling period, s.
    """,
    w="""
        w : array_like
            Frequencies, rad/s.
    """,
    at_frequencies="""
        Parameters
        ----------
        %(tf)s
        %(dt)s
        %(w)s
    """,
    response="""
        Parameters
        ----------
        %(tf)s
        n : int
            Number of samples.

        Returns
        -------
        numpy.ndarray
            The response to {input}, ``n`` samples.
    """,
)


class Margins(NamedTuple):
    """Stability margins of a loop (python-control's ``margin`` order).

    Parameters
    ----------
    gm_db : float
        Gain margin, dB (inf when the phase never reaches −180°), read at the
        −180° crossing nearest 0 dB.
    pm_deg : float
        Phase margin, deg, in [−180, 180) (inf when |L| never crosses 1), the
        smallest in magnitude.
    w_gm : float
        Phase crossover frequency where ``gm_db`` is read, rad/s (NaN when absent).
    w_pm : float
        Gain crossover frequency where ``pm_deg`` is read, rad/s (NaN when absent).
    """

    gm_db: float
    pm_deg: float
    w_gm: float
    w_pm: float


class MaxGain(NamedTuple):
    """Result of :func:`max_gain`.

    Parameters
    ----------
    k_max : float
        Largest multiple of ``step`` such that it and every smaller multiple meet
        the criteria (K^P: m/min/mm; rotary rad/min/mrad).
    k_exact : float
        The exact bound (sup of the admissible gains), same unit.
    gm_db : float
        Gain margin at ``k_max``, dB.
    pm_deg : float
        Phase margin at ``k_max``, deg.
    w_gm : float
        Phase crossover frequency at ``k_max``, rad/s.
    w_pm : float
        Gain crossover frequency at ``k_max``, rad/s.
    binding : str
        The criterion failing just above ``k_exact`` (``"gain margin"``,
        ``"phase margin"`` or ``"closed-loop stability"``).
    """

    k_max: float
    k_exact: float
    gm_db: float
    pm_deg: float
    w_gm: float
    w_pm: float
    binding: str


def _arr(x: ArrayLike, name: str) -> F64:
    a = np.ascontiguousarray(np.asarray(x, dtype=np.float64))
    if a.ndim != 1:
        raise ValueError(f"`{name}`: expected a 1-D array of coefficients/samples, got shape {a.shape}")
    return a


def _int(x: int, name: str, minimum: int = 0) -> int:
    try:
        v = operator.index(x)
    except TypeError:
        raise ValueError(f"`{name}`: expected an integer, got {x!r}") from None
    if v < minimum:
        raise ValueError(f"`{name}`: must be >= {minimum}, got {v}")
    return v


def _float(x: float, name: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}`: expected a number, got {x!r}") from None


# ------------------------------------------------------------------ polynomials and models


def polymul(a: ArrayLike, b: ArrayLike) -> F64:
    """Product of two polynomials in q⁻¹.

    Parameters
    ----------
    a, b : array_like
        Coefficients in q⁻¹ (unitless).

    Returns
    -------
    numpy.ndarray
        Coefficients of a·b, length ``len(a) + len(b) - 1``.
    """
    return _core.linear_polymul(_arr(a, "a"), _arr(b, "b"))


def series(num1: ArrayLike, den1: ArrayLike, num2: ArrayLike, den2: ArrayLike) -> tuple[F64, F64]:
    """Series connection (num1/den1)·(num2/den2), normalised to den[0] = 1.

    Parameters
    ----------
    num1, den1 : array_like
        First transfer function, coefficients in q⁻¹.
    num2, den2 : array_like
        Second transfer function, coefficients in q⁻¹.

    Returns
    -------
    num, den : numpy.ndarray
        The product, coefficients in q⁻¹ with ``den[0] = 1``.
    """
    return _core.linear_series(_arr(num1, "num1"), _arr(den1, "den1"), _arr(num2, "num2"), _arr(den2, "den2"))


@_DOCS
def with_integrator(num: ArrayLike, den: ArrayLike, te: float = 0.006) -> tuple[F64, F64]:
    """Series with the position integrator (3.2), ``te/(1 − q⁻¹)``.

    Turns the velocity loop (3.1) into the position open loop (3.3).

    Parameters
    ----------
    %(tf)s
    te : float
        Sampling period, s (6 ms in Ch.3, 1 ms in Ch.4 §3).

    Returns
    -------
    num, den : numpy.ndarray
        The position open loop, coefficients in q⁻¹.
    """
    return _core.linear_with_integrator(_arr(num, "num"), _arr(den, "den"), _float(te, "te"))


def force_integrator(den: ArrayLike, method: str | Sequence[float] = "ls") -> F64:
    """Smallest change of ``den`` giving an exact integrator, den(1) = 0.

    Printed models such as (4.10) lose their integrator in the rounding of their
    coefficients. ``den[0]`` is kept.

    Parameters
    ----------
    den : array_like
        Denominator coefficients in q⁻¹.
    method : {"ls", "last"} or sequence of float
        ``"ls"`` spreads the correction equally over q⁻¹…q⁻ⁿ (the same as
        factoring out (1 − q⁻¹) by least squares); ``"last"`` rescales the last
        coefficient only; n non-negative weights spread it in proportion
        (δ_i = −den(1)·w_i/Σw).

    Returns
    -------
    numpy.ndarray
        The corrected denominator, den(1) = 0.
    """
    d = _arr(den, "den")
    if isinstance(method, str):
        if method == "ls":
            w = None
        elif method == "last":
            w = np.zeros(max(d.size - 1, 0))
            if w.size:
                w[-1] = 1.0
        else:
            raise ValueError(f"`method`: expected 'ls', 'last' or a sequence of weights, got {method!r}")
    else:
        w = _arr(method, "weights")
    return _core.linear_force_integrator(d, w)


# ------------------------------------------------------------------ time responses


@_DOCS
def lsim(num: ArrayLike, den: ArrayLike, u: ArrayLike) -> F64:
    """Output of num/den for the input samples ``u``, from rest.

    Parameters
    ----------
    %(tf)s
    u : array_like
        Input samples (any unit).

    Returns
    -------
    numpy.ndarray
        Output samples, same length as ``u`` (unit of ``u`` times the gain's).
    """
    return _core.linear_lsim(_arr(num, "num"), _arr(den, "den"), _arr(u, "u"))


@_DOCS.using(input="a unit step")
def step_response(num: ArrayLike, den: ArrayLike, n: int) -> F64:
    """Unit-step response, samples 0 … n−1 (step applied at sample 0).

    %(response)s
    """
    return _core.linear_step_response(_arr(num, "num"), _arr(den, "den"), _int(n, "n"))


@_DOCS.using(input="a unit impulse at sample 0")
def impulse_response(num: ArrayLike, den: ArrayLike, n: int) -> F64:
    """Unit-impulse response, samples 0 … n−1.

    %(response)s
    """
    return _core.linear_impulse_response(_arr(num, "num"), _arr(den, "den"), _int(n, "n"))


# ------------------------------------------------------------------ frequency analysis


def frequencies(dt: float, n: int = 500, decades: float = 4.0) -> F64:
    """Log-spaced frequencies from ``decades`` below Nyquist up to π/dt.

    Parameters
    ----------
    dt : float
        Sampling period, s (finite, > 0).
    n : int
        Number of frequencies (>= 2).
    decades : float
        Span below the Nyquist frequency, decades.

    Returns
    -------
    numpy.ndarray
        ``n`` frequencies, rad/s, ending at π/dt.
    """
    dt = _float(dt, "dt")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"`dt`: sampling period must be finite and > 0 s, got {dt}")
    wn = np.pi / dt
    return np.logspace(np.log10(wn) - float(decades), np.log10(wn), _int(n, "n", 2))


@_DOCS
def freqresp(num: ArrayLike, den: ArrayLike, dt: float, w: ArrayLike) -> npt.NDArray[np.complex128]:
    """Complex frequency response G(exp(j·w·dt)) at ``w``.

    %(at_frequencies)s

    Returns
    -------
    numpy.ndarray of complex
        G at each frequency (unitless ratio of the model's output and input units).
    """
    re, im = _core.linear_freqresp(_arr(num, "num"), _arr(den, "den"), _float(dt, "dt"), _arr(w, "w"))
    return re + 1j * im


@_DOCS
def nichols(num: ArrayLike, den: ArrayLike, dt: float, w: ArrayLike) -> tuple[F64, F64]:
    """Black–Nichols data ``(phase_deg, gain_db)`` at ``w``.

    The phase is unwrapped along ``w`` and shifted so that its first point lies
    in (−360°, 0°], as on the thesis's Figs 3.5 and 4.17.

    %(at_frequencies)s

    Returns
    -------
    phase_deg, gain_db : numpy.ndarray
        Phase, deg, and gain, dB, at each frequency.
    """
    return _core.linear_nichols(_arr(num, "num"), _arr(den, "den"), _float(dt, "dt"), _arr(w, "w"))


def poles(den: ArrayLike) -> npt.NDArray[np.complex128]:
    """Poles (roots in z) of a denominator in q⁻¹.

    Parameters
    ----------
    den : array_like
        Denominator coefficients in q⁻¹.

    Returns
    -------
    numpy.ndarray of complex
        The ``len(den) - 1`` poles in the z plane (unitless).
    """
    re, im = _core.linear_roots(_arr(den, "den"))
    return re + 1j * im


def is_stable(den: ArrayLike) -> bool:
    """Whether every pole of ``den`` lies strictly inside the unit circle (Jury test).

    Parameters
    ----------
    den : array_like
        Denominator coefficients in q⁻¹.

    Returns
    -------
    bool
        True when the polynomial is stable.
    """
    return _core.linear_is_stable_poly(_arr(den, "den"))


@_DOCS
def closed_loop_stable(num: ArrayLike, den: ArrayLike, k: float = 1.0) -> bool:
    """Whether the unity negative-feedback loop around k·num/den is stable.

    Parameters
    ----------
    %(tf)s
    k : float
        Loop gain (unitless, multiplies num/den).

    Returns
    -------
    bool
        True when every closed-loop pole lies inside the unit circle.
    """
    return _core.linear_closed_loop_stable(_arr(num, "num"), _arr(den, "den"), _float(k, "k"))


@_DOCS
def margin(num: ArrayLike, den: ArrayLike, dt: float) -> Margins:
    """Gain and phase margins of the loop num/den sampled at ``dt``.

    Raises ``ValueError`` for an improper model or an open loop with a pole
    outside the unit circle (integrators at z = 1 are allowed).

    Parameters
    ----------
    %(tf)s
    %(dt)s

    Returns
    -------
    Margins
        Gain margin (dB), phase margin (deg) and their frequencies (rad/s).
    """
    return Margins(*_core.linear_margin(_arr(num, "num"), _arr(den, "den"), _float(dt, "dt")))


@_DOCS
def max_gain(
    num: ArrayLike,
    den: ArrayLike,
    dt: float,
    gm_db: float = 15.0,
    pm_deg: float = 70.0,
    scale: float = KP_SCALE,
    step: float = 0.1,
) -> MaxGain:
    """K^P,max of (2.39): the largest gain on the grid step, 2·step, … meeting (2.28).

    The loop is K·scale·num/den; it must be closed-loop stable with GM ≥
    ``gm_db`` and PM ≥ ``pm_deg`` for K and every smaller grid gain. On (3.3)
    this gives 3.4 (Table 3.1), exact bound ≈ 3.47.

    Parameters
    ----------
    %(tf)s
    %(dt)s
    gm_db : float
        Required gain margin, dB (15 in (2.28)).
    pm_deg : float
        Required phase margin, deg (70 in (2.28)).
    scale : float
        Loop gain per unit of K; the default 1000/60 turns K^P in m/min/mm into 1/s.
    step : float
        Grid step of K (K^P: m/min/mm).

    Returns
    -------
    MaxGain
        ``k_max`` (grid gain), ``k_exact``, the margins at ``k_max`` and the binding criterion.
    """
    return MaxGain(
        *_core.linear_max_gain(
            _arr(num, "num"),
            _arr(den, "den"),
            _float(dt, "dt"),
            _float(gm_db, "gm_db"),
            _float(pm_deg, "pm_deg"),
            _float(scale, "scale"),
            _float(step, "step"),
        )
    )


# ------------------------------------------------------------------ identification


def identify_arx(u: ArrayLike, y: ArrayLike, na: int, nb: int, delay: int = 1) -> tuple[F64, F64]:
    """Least-squares ARX identification, A(q⁻¹) y(t) = B(q⁻¹) u(t − delay) + e(t).

    MATLAB ``arx([na nb nk])`` convention: A = 1 + a₁q⁻¹ + … + a_na q⁻ⁿᵃ,
    B = b₀ + … + b_{nb−1} q⁻⁽ⁿᵇ⁻¹⁾; (3.1) is na = 3, nb = 2, delay = 1. The
    regression starts at sample max(na, delay + nb − 1), so nothing is assumed
    about the data before the record. ``ValueError`` for empty or non-finite
    records, orders larger than the data allow, or regressors that the input
    does not excite.

    Parameters
    ----------
    u : array_like
        Input samples (e.g. velocity command, m/min).
    y : array_like
        Output samples, same length (e.g. measured velocity, m/min).
    na : int
        Order of A.
    nb : int
        Number of coefficients of B (>= 1).
    delay : int
        Input delay nk, samples.

    Returns
    -------
    num, den : numpy.ndarray
        The model in q⁻¹: ``num`` with the delay as leading zeros (length
        delay + nb), ``den[0] = 1``.
    """
    return _core.linear_identify_arx(
        _arr(u, "u"), _arr(y, "y"), _int(na, "na"), _int(nb, "nb", 1), _int(delay, "delay")
    )
