"""oga-rs: variable-gain contouring control (OGA) for 5-axis machine tools.

Rust core (drive simulation, kinematics, contour error, gain searches) with a
Python surface of Polars DataFrames. Reference: T. Q. Duong, *Variable gain
contouring control for multi-axis machine tools*, Univ. Paris-Saclay, 2018.
"""

from . import data, gpc, linear
from ._core import __version__
from .contour import Tool, contour_error, contour_summary
from .io import read_toolpath, write_toolpath
from .machine import AXES, Machine
from .planning import PlanError, PlanReport, plan
from .setpoints import Setpoints
from .simulation import simulate, velocity_step_response

__all__ = [
    "AXES",
    "Machine",
    "PlanError",
    "PlanReport",
    "Setpoints",
    "Tool",
    "__version__",
    "contour_error",
    "contour_summary",
    "data",
    "gpc",
    "linear",
    "plan",
    "read_toolpath",
    "simulate",
    "velocity_step_response",
    "write_toolpath",
]
