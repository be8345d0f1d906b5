"""oga-rs: variable-gain contouring control (OGA) for 5-axis machine tools.

Rust core (drive simulation, kinematics, contour error, gain searches) with a
Python surface of Polars DataFrames. Reference: T. Q. Duong, *Variable gain
contouring control for multi-axis machine tools*, Univ. Paris-Saclay, 2018.
"""

from ._core import __version__
from .machine import AXES, Machine
from .contour import Tool, contour_error, contour_summary

__all__ = ["AXES", "Machine", "Tool", "__version__", "contour_error", "contour_summary"]
