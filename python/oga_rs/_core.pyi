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
