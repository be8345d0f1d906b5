"""Cross-check: the Rust drive equals the independent Python reference (benchmarks/reference_drive.py)."""

import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.reference_drive import ReferenceDrive  # noqa: E402


@pytest.mark.parametrize("axis,friction", [("Y", True), ("Z", False), ("A", True)])
def test_rust_equals_python_reference(machine, axis, friction):
    n = 60
    t = np.arange(n) * machine.te
    x = 3.0 * np.sin(np.linspace(0, 3, n)) ** 2
    kp = 1.0 + 0.5 * np.cos(np.arange(n) * 0.3) ** 2
    cols = {c: np.zeros(n) for c in oga_rs.AXES}
    cols[axis] = x
    sp = pl.DataFrame({"t": t, **cols})
    r = oga_rs.simulate(machine, sp, kp={axis: kp}, kf={axis: 0.85}, axes=(axis,), friction=friction)
    ref = ReferenceDrive(machine, axis, machine.te, friction=friction).simulate(x, kp, np.full(n, 0.85), np.ones(n))
    np.testing.assert_allclose(r[axis].to_numpy(), ref, rtol=0, atol=1e-9)
