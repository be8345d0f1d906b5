"""Joint setpoints checked once: the arrays, T_e and the axes every stage needs.

A setpoint table (``t`` in s and the machine's joints in mm / deg, from
:func:`oga_rs.plan` or a file) passes through simulation, contour error and the
gain searches. Each of them needs the same checked arrays; :class:`Setpoints`
holds them, made once by :meth:`Setpoints.of`, so that a search does not check
and convert the same table at every stage. Every function that takes a
setpoint DataFrame also takes a :class:`Setpoints`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from .machine import frame_axes

__all__ = ["MOVING_TOL", "Setpoints", "sample_period"]

#: An axis whose setpoints span less than this (mm or deg) does not move: a
#: constant A of 25° stored with rounding noise must not make a 4-axis problem
#: a 5-axis one.
MOVING_TOL = 1e-6


def sample_period(t: np.ndarray, name: str = "t") -> float:
    """The uniform sampling period of a time column, s.

    Raises ``ValueError`` naming the first sample where ``t`` is not finite,
    not increasing, or not uniformly spaced (relative 1e-6).

    Parameters
    ----------
    t : numpy.ndarray
        Time samples, s.
    name : str
        Column name in error messages.

    Returns
    -------
    float
        The period T_e, s.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"`{name}` needs at least 2 samples")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"`{name}` at sample {bad[0]}: not finite ({t[bad[0]]})")
    dt = np.diff(t)
    nonmono = np.flatnonzero(dt <= 0.0)
    if nonmono.size:
        k = nonmono[0] + 1
        raise ValueError(f"`{name}` at sample {k}: time is not increasing ({t[k - 1]} -> {t[k]})")
    te = float((t[-1] - t[0]) / (t.size - 1))
    off = np.flatnonzero(np.abs(dt - te) > 1e-6 * te + 1e-12)
    if off.size:
        k = off[0] + 1
        raise ValueError(f"`{name}` at sample {k}: non-uniform sampling (step {dt[k - 1]} s, mean {te} s)")
    return te


@dataclass(frozen=True, eq=False)
class Setpoints:
    """A setpoint table with its checked arrays.

    Make it with :meth:`of`; the fields are read-only views of one check.

    Parameters
    ----------
    frame : polars.DataFrame
        The table as given (``t``, the joints, optional ``s`` and ``motion``).
    joints : tuple of str
        The machine's joints in array order (:attr:`oga_rs.Machine.axes`).
    t : numpy.ndarray (N,)
        Time samples, s (uniform).
    te : float
        Sampling period T_e, s.
    q : numpy.ndarray (N, 5)
        Joint setpoints in ``joints`` order, mm and deg, C-contiguous float64.
    """

    frame: pl.DataFrame
    joints: tuple[str, ...]
    t: np.ndarray
    te: float
    q: np.ndarray
    _moving: dict[float, tuple[str, ...]] = field(default_factory=dict, repr=False)

    @classmethod
    def of(cls, setpoints: Any, joints: Sequence[str] | None = None) -> Setpoints:
        """Check a setpoint table once (a :class:`Setpoints` is returned as it is).

        Parameters
        ----------
        setpoints : polars.DataFrame or Setpoints
            ``t`` (s, uniform) and the joints (mm, deg).
        joints : sequence of str, optional
            The machine's joints (:attr:`oga_rs.Machine.axes`); default: from
            the columns (:func:`oga_rs.machine.frame_axes`).

        Returns
        -------
        Setpoints
            The checked arrays.

        Raises
        ------
        TypeError
            ``setpoints`` is not a DataFrame.
        ValueError
            A missing column, a non-finite value or a non-uniform ``t``,
            naming the column and the sample.
        """
        if isinstance(setpoints, Setpoints):
            if joints is not None and tuple(joints) != setpoints.joints:
                raise ValueError(
                    f"`setpoints` were checked for the joints {', '.join(setpoints.joints)}, not {', '.join(joints)}"
                )
            return setpoints
        if not isinstance(setpoints, pl.DataFrame):
            raise TypeError(f"`setpoints` must be a polars DataFrame (see oga_rs.plan), got {type(setpoints).__name__}")
        joints = frame_axes(setpoints.columns) if joints is None else tuple(joints)
        missing = [c for c in ("t", *joints) if c not in setpoints.columns]
        if missing:
            raise ValueError(f"`setpoints` lacks column(s) {missing}")
        t = setpoints["t"].cast(pl.Float64).to_numpy()
        te = sample_period(t)
        q = np.ascontiguousarray(setpoints.select(pl.col(a).cast(pl.Float64) for a in joints).to_numpy())
        bad = np.argwhere(~np.isfinite(q))
        if bad.size:
            k, j = bad[0]
            raise ValueError(f"`setpoints.{joints[j]}` at sample {k}: not finite ({q[k, j]})")
        return cls(setpoints, joints, t, te, q)

    def __len__(self) -> int:
        return self.q.shape[0]

    def column(self, axis: str) -> np.ndarray:
        """The setpoints of one joint, mm or deg (a contiguous copy)."""
        return np.ascontiguousarray(self.q[:, self.joints.index(axis)])

    def moving(self, tol: float = MOVING_TOL) -> tuple[str, ...]:
        """The joints whose setpoints span more than ``tol`` (mm or deg), in joint order."""
        if tol not in self._moving:
            span = self.q.max(axis=0) - self.q.min(axis=0)
            self._moving[tol] = tuple(a for a, d in zip(self.joints, span) if float(d) > tol)
        return self._moving[tol]

    def search_axes(self, axes: Sequence[str] | str | None) -> tuple[str, ...]:
        """The axes a search simulates: the given ones (a list or ``"Y,Z"``),
        or with ``None`` the moving ones; an empty selection or an unknown
        name is an error naming ``axes``."""
        if axes is None:
            found = self.moving()
            if not found:
                raise ValueError(f"`axes`: no axis moves in these setpoints (every span <= {MOVING_TOL:g} mm or deg)")
            return found
        if isinstance(axes, str):
            axes = [a.strip() for a in axes.split(",") if a.strip()]
        out = tuple(axes)
        if not out:
            raise ValueError("`axes` is empty: name at least one axis, or pass None for the moving axes")
        for a in out:
            if a not in self.joints:
                raise ValueError(f"unknown axis name {a!r} in `axes` (expected one of {', '.join(self.joints)})")
        return out

    def cutting(self) -> np.ndarray | None:
        """Per sample, does the setpoint cut: its ``motion`` is "feed" (None
        without a ``motion`` column: every sample cuts). The reference mask of
        :func:`oga_rs.contour_error` and of the searches' objective."""
        return cutting_of(self.frame)

    def check_limits(self, limits: Any, axes: Sequence[str]) -> None:
        """Refuse setpoints that already violate Table 2.2's V and A limits
        (a trajectory the drives cannot be asked to follow is not searched).

        Parameters
        ----------
        limits : callable
            ``limits(axis) -> (V^max, A^max, J^max)`` in mm or deg per s, s², s³
            (:meth:`oga_rs.Machine.limits_internal`).
        axes : sequence of str
            The axes to check.
        """
        for a in axes:
            v_max, a_max, _ = limits(a)
            v = np.diff(self.q[:, self.joints.index(a)]) / self.te
            for name, val, lim in (("velocity", v, v_max), ("acceleration", np.diff(v) / self.te, a_max)):
                k = np.flatnonzero(np.abs(val) > lim * (1 + 1e-6))
                if k.size:
                    raise ValueError(
                        f"setpoints of axis {a} violate the {name} limit at sample {k[0] + 1} "
                        f"({abs(val[k[0]]):.4g} > {lim:.4g}); plan them with oga_rs.plan first"
                    )


def cutting_of(setpoints: pl.DataFrame) -> np.ndarray | None:
    """Per sample, does the setpoint cut (see :meth:`Setpoints.cutting`)."""
    if "motion" not in setpoints.columns:
        return None
    return (setpoints["motion"] == "feed").fill_null(True).to_numpy()
