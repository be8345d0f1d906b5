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

# --- drive simulation (rust/src/drive.rs) ---
def simulate_axes(
    machine: MachineCore,
    te: float,
    axes: Sequence[str],
    x_refs: Sequence[npt.NDArray[np.float64]],
    kp: Sequence[npt.NDArray[np.float64]],
    kf: Sequence[npt.NDArray[np.float64]],
    kg: Sequence[npt.NDArray[np.float64]],
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
    record_currents: bool = False,
) -> list[dict[str, npt.NDArray[np.float64]]]: ...
def velocity_step_response(
    machine: MachineCore,
    axis: str,
    amplitude: float,
    te: float,
    duration: float,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
) -> npt.NDArray[np.float64]: ...

# --- constraints (rust/src/constraints.rs) ---
def axis_utilisation(
    machine: MachineCore,
    axis: str,
    te: float,
    x: npt.NDArray[np.float64],
    i_util: npt.NDArray[np.float64],
    di_abs: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]: ...
