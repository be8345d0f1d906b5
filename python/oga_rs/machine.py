"""The machine description (Mikron UCP 710 by default).

A :class:`Machine` wraps the validated Rust ``MachineCore``. Values are read
from the TOML text the core serialises, so Python and Rust always agree.
Units: mm, degrees, seconds, m/min (linear) or rpm (rotary), A.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from . import _core

__all__ = ["AXES", "ALL_AXES", "KINEMATICS_KINDS", "Machine", "frame_axes"]

#: The five joints of the bundled Mikron (Fig 2.1): linear X, Y, Z (mm), rotary
#: A, C (deg). A machine's own joints are :attr:`Machine.axes`.
AXES: tuple[str, ...] = ("X", "Y", "Z", "A", "C")
#: Every joint name a machine can have, in array order (A and B are the
#: tilting axis of an A/C or a B/C table, column 3 of every joint array).
ALL_AXES: tuple[str, ...] = ("X", "Y", "Z", "A", "B", "C")
#: ``[kinematics] kind`` values and the tilting axis of each.
KINEMATICS_KINDS: dict[str, str] = {"table_ac": "A", "table_bc": "B"}


def frame_axes(columns) -> tuple[str, ...]:
    """The joints a setpoint or response table holds, from its column names:
    ``X, Y, Z, B, C`` when it has a B column and no A column (a B/C machine's),
    else ``X, Y, Z, A, C``.

    Parameters
    ----------
    columns : iterable of str
        Column names (e.g. ``df.columns``).

    Returns
    -------
    tuple of str
        The five joint names in array order.
    """
    cols = set(columns)
    return ("X", "Y", "Z", "B", "C") if "B" in cols and "A" not in cols else AXES


class Machine:
    """A validated machine description.

    Build it with :meth:`from_toml` or :meth:`mikron_ucp710`; it is immutable,
    :meth:`with_values` returns a modified copy. Units: mm, deg, s, m/min
    (linear) or rpm (rotary), A; K^P in m/min/mm (rotary rad/min/mrad).

    Parameters
    ----------
    core : oga_rs._core.MachineCore
        The validated core description.
    source : str, optional
        Where it was read from (file path, "mikron_ucp710 (bundled)").
    """

    __slots__ = ("_core", "_data", "source")

    def __init__(self, core: _core.MachineCore, source: str | None = None) -> None:
        self._core = core
        self._data: dict[str, Any] = tomllib.loads(core.to_toml_str())
        self.source = source

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Machine:
        """Load a machine TOML file. ``ValueError`` names the offending field."""
        p = Path(path)
        text = p.read_text(encoding="utf-8")
        try:
            core = _core.MachineCore.from_toml_str(text)
        except ValueError as e:
            raise ValueError(f"{p}: {e}") from None
        return cls(core, source=str(p))

    @classmethod
    def bundled(cls, name: str) -> Machine:
        """A bundled machine by name (``oga_rs.data.machines()``).

        Parameters
        ----------
        name : str
            ``"mikron_ucp710"`` (A/C table, the thesis's machine) or
            ``"generic_bc_trunnion"`` (B/C trunnion, drive values assumed).

        Returns
        -------
        Machine
            The machine description.
        """
        from . import data

        if name == "mikron_ucp710":
            return cls.mikron_ucp710()
        m = cls.from_toml(data.machine_path(name))
        m.source = f"{name} (bundled)"
        return m

    @classmethod
    def from_toml_text(cls, text: str, source: str | None = None) -> Machine:
        """Parse a machine TOML text (as recorded in saved results)."""
        return cls(_core.MachineCore.from_toml_str(text), source=source or "TOML text")

    @classmethod
    def mikron_ucp710(cls, friction: str = "stiction") -> Machine:
        """The bundled Mikron UCP 710 (``fixtures/machines/mikron_ucp710.toml``).

        Parameters
        ----------
        friction : {"stiction", "compensated", "regularised"}
            Friction set-up of every axis (see :meth:`with_friction`); the
            default is the file's, the thesis reproduction.

        Returns
        -------
        Machine
            The bundled machine description.
        """
        m = cls(_core.MachineCore.mikron_ucp710(), source="mikron_ucp710 (bundled)")
        return m if friction == "stiction" else m.with_friction(friction)

    def with_friction(self, variant: str) -> Machine:
        """A copy with every axis switched to a friction variant.

        Parameters
        ----------
        variant : {"stiction", "compensated", "regularised"}
            ``"stiction"``: (A.9) with a stick state at V = 0, no compensation
            (the bundled thesis reproduction). ``"compensated"``: the same law
            with the CNC's friction compensation on (current pulse a_fc (A),
            decay t_fc (s) of ``axes.<X>.friction_compensation``).
            ``"regularised"``: (A.9) without a stick state, a line through the
            band |V| < ``axes.<X>.friction.band`` (m/min, rev/min rotary).

        Returns
        -------
        Machine
            The copy (this machine is unchanged).

        Raises
        ------
        ValueError
            For an unknown variant name.
        """
        core = self._core.with_friction_variant(str(variant))
        return Machine(core, source=f"{self.source} (friction: {variant})")

    def to_toml(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write every value back as TOML (lossless). Refuses to replace an
        existing file unless ``overwrite=True``."""
        p = Path(path)
        if p.exists() and not overwrite:
            raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
        header = f"# oga-rs machine description written from {self.source or 'memory'}\n"
        p.write_text(header + self._core.to_toml_str(), encoding="utf-8")
        return p

    def with_values(self, values: Mapping[str, float | bool | str]) -> Machine:
        """A copy with dotted-path values replaced.

        Parameters
        ----------
        values : mapping of str to float, bool or str
            Dotted paths of the machine TOML and their new values, e.g.
            ``{"axes.Y.velocity_pi.kp": 0.7}`` (units of the file); switches
            and names take ``bool`` / ``str`` (``{"axes.Y.friction.law": "regularised"}``).

        Returns
        -------
        Machine
            The copy, validated (this machine is unchanged).
        """
        numbers = [(k, float(v)) for k, v in values.items() if not isinstance(v, (bool, str))]
        settings = [(k, v) for k, v in values.items() if isinstance(v, (bool, str))]
        core = self._core
        if numbers:
            core = core.with_values(numbers)
        if settings:
            core = core.with_settings(settings)
        return Machine(core, source=f"{self.source} (modified)")

    # ------------------------------------------------------------- accessors
    @property
    def name(self) -> str:
        return self._data["machine"]["name"]

    @property
    def te(self) -> float:
        """Position-loop period T_e, s."""
        return float(self._data["machine"]["te"])

    @property
    def data(self) -> dict[str, Any]:
        """All values as nested dicts (a copy)."""
        return tomllib.loads(self._core.to_toml_str())

    @property
    def kinematics_kind(self) -> str:
        """``[kinematics] kind``: ``"table_ac"`` (A about X, then C) or ``"table_bc"`` (B about Y, then C)."""
        return str(self._data["kinematics"].get("kind", "table_ac"))

    @property
    def tilt_axis(self) -> str:
        """The axis that tilts the table: ``"A"`` or ``"B"``."""
        return KINEMATICS_KINDS[self.kinematics_kind]

    @property
    def axes(self) -> tuple[str, ...]:
        """The machine's five joints in array order: X, Y, Z (mm), the tilt axis and C (deg)."""
        return ("X", "Y", "Z", self.tilt_axis, "C")

    def check_axis(self, name: str, what: str = "axis name") -> str:
        """``name`` if it is one of :attr:`axes`, else ``ValueError`` naming the machine's axes.

        Parameters
        ----------
        name : str
            An axis name.
        what : str
            How the message calls it (``"axis name"``, ``"column"``).

        Returns
        -------
        str
            ``name``.
        """
        if name not in self.axes:
            raise ValueError(
                f"unknown {what} {name!r}: the {self.kinematics_kind} machine {self.name!r} has the axes "
                f"{', '.join(self.axes)}"
            )
        return name

    def axis(self, name: str) -> dict[str, Any]:
        """Parameters of one axis (one of :attr:`axes`)."""
        self.check_axis(name)
        return self._data["axes"][name]

    def kp_range(self, name: str) -> tuple[float, float]:
        """Admissible K^P range of Table 3.1, m/min/mm (rotary rad/min/mrad)."""
        lo, hi = self.axis(name)["gains"]["kp_range"]
        return float(lo), float(hi)

    def kf_range(self, name: str) -> tuple[float, float]:
        """Admissible K^F range of Table 3.1 (unitless)."""
        lo, hi = self.axis(name)["gains"]["kf_range"]
        return float(lo), float(hi)

    # ----------------------------------------------------------- kinematics
    def ikt(self, cl_u, previous=None):
        """Inverse kinematics: (N, 6) [x, y, z, i, j, k] workpiece C_L (mm) and
        tool axis -> (N, 5) joints in the order of :attr:`axes` (mm, deg). See :mod:`oga_rs.kinematics`."""
        from .kinematics import ikt

        return ikt(self, cl_u, previous=previous)

    def fkt(self, q):
        """Forward kinematics: (N, 5) joints -> (N, 6) [x, y, z, i, j, k]."""
        from .kinematics import fkt

        return fkt(self, q)

    def limits_internal(self, name: str) -> tuple[float, float, float]:
        """V^max, A^max, J^max of Table 2.2 in axis units: mm/s, mm/s^2, mm/s^3
        (linear) or deg/s, deg/s^2, deg/s^3 (rotary)."""
        self.axis(name)  # ValueError naming an unknown axis
        return self._core.limits_internal(name)

    def current_increment_limit(self, name: str) -> float:
        """ΔI^max = k_I·I^n of (2.38), A per current-loop sample."""
        self.axis(name)
        return self._core.current_increment_limit(name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Machine) and self._core == other._core

    def __repr__(self) -> str:
        return f"Machine({self.name!r}, te={self.te}, source={self.source!r})"
