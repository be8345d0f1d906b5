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

# --- contour error (rust/src/bindings/contour.rs) ---------------------------

class ContourReference:
    """Reference path with precomputed contact points and normals (mm, deg)."""

    def __init__(
        self,
        ref_clu: npt.NDArray[np.float64],
        tool_kind: str,
        tool_big_r: float,
        tool_r: float,
        tilt_deg: float,
        yaw_deg: float,
        estimator: str = "exact",
        window_back: int = 100,
        window_ahead: int = 100,
        min_step: float = 1e-6,
        max_feed_angle_deg: float = 45.0,
        drop_standstill: bool = False,
        flank_height: float | None = None,
    ) -> None: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def n_not_converged(self) -> int: ...
    @property
    def estimator(self) -> str: ...
    def contacts(self) -> dict[str, npt.NDArray[np.float64]]: ...
    def evaluate(self, act_clu: npt.NDArray[np.float64]) -> dict[str, npt.NDArray[np.float64]]: ...
    def sum_sq_batch(
        self,
        candidates: npt.NDArray[np.float64],
        history: npt.NDArray[np.float64] | None = None,
        start_segment: int = 0,
        start_sample: int = 0,
    ) -> npt.NDArray[np.float64]: ...
