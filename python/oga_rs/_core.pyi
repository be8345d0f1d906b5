"""Type stubs of the Rust extension ``oga_rs._core`` (thin bindings)."""

from typing import Sequence

import numpy as np
import numpy.typing as npt

__version__: str

class MachineCore:
    @staticmethod
    def from_toml_str(text: str) -> MachineCore: ...
    @staticmethod
    def mikron_ucp710() -> MachineCore: ...
    def to_toml_str(self) -> str: ...
    def with_values(self, values: Sequence[tuple[str, float]]) -> MachineCore: ...

# --- kinematics (rust/src/bindings/kinematics.rs) ---------------------------
def ikt(
    machine: MachineCore,
    cl_u: npt.NDArray[np.float64],
    previous: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.float64]:
    """(N, 6) [x, y, z, i, j, k] (mm) -> (N, 5) [X, Y, Z, A, C] (mm, deg)."""

def fkt(machine: MachineCore, q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(N, 5) [X, Y, Z, A, C] (mm, deg) -> (N, 6) [x, y, z, i, j, k]."""

# --- feedrate planning (rust/src/bindings/feedrate.rs) ----------------------
def plan(
    machine: MachineCore,
    cl_u: npt.NDArray[np.float64],
    feed: npt.NDArray[np.float64],
    programmed: float,
    te: float | None = None,
    margin: float = 0.98,
    max_iterations: int = 80,
) -> dict[str, object]:
    """Keys: t, s, q (n, 5), feed (m/min), n_samples, te, cycle_time,
    lower_bound_time, filter_time, iterations, path_length, stops,
    peaks (5, 3), limits (5, 3)."""

def axis_utilisation(
    machine: MachineCore,
    q: npt.NDArray[np.float64],
    te: float,
    at_rest: bool = True,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(peaks (5, 3), limits (5, 3)): |v|, |a|, |j| by (2.30), mm or deg per s^n."""
