"""FKT / IKT of a tilting-rotary-table machine: ``[kinematics] kind``.

Conventions (ARCHITECTURE.md; written out at the top of
``rust/src/kinematics/table_ac.rs`` and ``table_bc.rs``): the tool is fixed
along machine +Z; the table tilts by the tilt axis T and the rotary table turns
by C about the table normal. ``kind = "table_ac"`` (the default, the Mikron UCP
710): T = A about machine X, R = R_x(A) R_z(C), tool axis in the workpiece
frame ``u_w = (sin A sin C, sin A cos C, cos A)``. ``kind = "table_bc"`` (a
trunnion, LinuxCNC's xyzbc-trt): T = B about machine Y, R = R_y(B) R_z(C),
``u_w = (-sin B cos C, sin B sin C, cos B)``. With the usual active rotations,
a workpiece point ``p_w`` sits at machine position
``p_m = pivot + R (workpiece_origin + p_w)`` and the tool tip is
``tool_length`` below the spindle gauge point ``(X, Y, Z)``. Joint arrays are
``[X, Y, Z, T, C]`` (:attr:`oga_rs.Machine.axes`).

IKT picks the branch inside the T (and C) range closest to the previous pose,
unwraps C (no 360° jumps) and keeps C at T = 0. ``u`` is normalised; a norm off
1 by more than 1e-4, a non-finite value or an unreachable pose raises
``ValueError`` naming the sample (row) index.

Units: mm and degrees.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import _core

if TYPE_CHECKING:  # pragma: no cover
    from .machine import Machine

__all__ = ["ikt", "fkt", "toolpath_from_joints", "UNIT_TOLERANCE"]

#: Accepted deviation of |u| from 1 before normalisation (see rust/src/kinematics.rs).
UNIT_TOLERANCE = 1e-4


def _core_of(machine: Any) -> _core.MachineCore:
    core = getattr(machine, "_core", machine)
    if not isinstance(core, _core.MachineCore):
        raise TypeError(f"expected an oga_rs.Machine, got {type(machine).__name__}")
    return core


def _axes_of(machine: Any) -> tuple[str, ...]:
    """The joint names of a Machine (or of a bare MachineCore), in array order."""
    axes = getattr(machine, "axes", None)
    if axes is not None:
        return tuple(axes)
    import tomllib

    kind = tomllib.loads(_core_of(machine).to_toml_str())["kinematics"].get("kind", "table_ac")
    return ("X", "Y", "Z", "B" if kind == "table_bc" else "A", "C")


def _as_rows(a: Any, width: int, name: str, columns: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"`{name}` must have shape (N, {width}) with columns {columns}, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def ikt(machine: Machine, cl_u: Any, previous: Any = None) -> np.ndarray:
    """Inverse kinematics.

    Parameters
    ----------
    machine : Machine
    cl_u : array (N, 6)
        ``[x, y, z, i, j, k]``: tool tip C_L in the workpiece frame (mm) and tool
        axis u (unit vector, workpiece frame).
    previous : array (5,), optional
        The pose ``[X, Y, Z, T, C]`` before row 0 (mm, deg; T = A or B, the
        machine's tilt axis); only T and C are used, to choose the branch and
        unwrap C. Default T = C = 0.

    Returns
    -------
    ndarray (N, 5)
        ``[X, Y, Z, T, C]`` in mm and degrees (the order of :attr:`Machine.axes`).
    """
    rows = _as_rows(cl_u, 6, "cl_u", "[x, y, z, i, j, k]")
    prev = None
    if previous is not None:
        prev = np.ascontiguousarray(np.asarray(previous, dtype=np.float64).reshape(-1))
        if prev.shape != (5,):
            raise ValueError(f"`previous` must have 5 values [X, Y, Z, T, C], got shape {prev.shape}")
    return _core.ikt(_core_of(machine), rows, prev)


def fkt(machine: Machine, q: Any) -> np.ndarray:
    """Forward kinematics of the machine.

    Parameters
    ----------
    machine : Machine
        The machine (its kinematic chain).
    q : array_like (N, 5)
        Joint positions ``[X, Y, Z, T, C]`` (T = A or B, :attr:`Machine.axes`), mm and deg.

    Returns
    -------
    numpy.ndarray (N, 6)
        ``[x, y, z, i, j, k]``: tool tip C_L in the workpiece frame (mm) and the
        unit tool axis.
    """
    rows = _as_rows(q, 5, "q", "[X, Y, Z, T, C]")
    return _core.fkt(_core_of(machine), rows)


def toolpath_from_joints(machine: Machine, joints: Any) -> Any:
    """The toolpath table of a joint-form program, keeping its joint values.

    Parameters
    ----------
    machine : Machine
        The machine (its kinematic chain).
    joints : polars.DataFrame
        Columns ``X, Y, Z`` (mm) and the machine's rotary axes (``A, C`` or
        ``B, C``, deg) per block, as :func:`oga_rs.io.read_gcode_joints`
        returns them; ``block``, ``line``, ``feed`` (m/min) and any further
        columns are carried over.

    Returns
    -------
    polars.DataFrame
        ``block, line, x, y, z, i, j, k, feed`` (C_L in the workpiece frame
        by the FKT, mm; unit tool axis) plus the programmed rotary joints
        (``A, C`` or ``B, C``, deg).
        :func:`oga_rs.plan` follows a table with these columns on the
        programmed joint values and winding (C is not re-derived from the tool
        axis) and interpolates the joints linearly between blocks.
    """
    import polars as pl

    if not isinstance(joints, pl.DataFrame):
        raise TypeError(f"joints must be a polars DataFrame, got {type(joints).__name__}")
    axes = machine.axes
    other = ({"A", "B"} - {machine.tilt_axis}).pop()
    if other in joints.columns:
        raise ValueError(
            f"joints have the column {other}, but the {machine.kinematics_kind} machine {machine.name!r} has the "
            f"axes {', '.join(axes)}"
        )
    missing = [c for c in axes if c not in joints.columns]
    if missing:
        raise ValueError(f"joints lack the column(s) {', '.join(missing)} (needs {', '.join(axes)})")
    q = joints.select([pl.col(c).cast(pl.Float64) for c in axes]).to_numpy()
    bad = ~np.isfinite(q)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        where = f"row {r}" + (f", line {joints['line'][int(r)]}" if "line" in joints.columns else "")
        raise ValueError(f"joints {where}: column {axes[c]} is {q[r, c]!r}")
    p = fkt(machine, q)
    n = joints.height
    out: dict[str, pl.Series | np.ndarray] = {
        "block": joints["block"] if "block" in joints.columns else pl.Series(np.arange(n, dtype=np.int64)),
        "line": joints["line"] if "line" in joints.columns else pl.Series(np.arange(1, n + 1, dtype=np.int64)),
    }
    for k, c in enumerate("xyzijk"):
        out[c] = p[:, k]
    out["feed"] = (
        joints["feed"].cast(pl.Float64) if "feed" in joints.columns else pl.Series([None] * n, dtype=pl.Float64)
    )
    out[machine.tilt_axis] = q[:, 3]
    out["C"] = q[:, 4]
    df = pl.DataFrame(out)
    extra = [c for c in joints.columns if c not in df.columns and c not in ("X", "Y", "Z")]
    if extra:
        df = df.with_columns([joints[c] for c in extra])
    return df
