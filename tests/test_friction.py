"""Friction variants (rust/src/friction.rs): (A.9) with stiction, regularised (A.9),
and the CNC's friction compensation at reversals, against the plain-Python
reference drive (benchmarks/reference_drive.py) and on the circular
quadrant-glitch test."""

import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import Machine
from oga_rs.friction import circle_setpoints, reversal_glitch, reversal_instants

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.reference_drive import ReferenceDrive  # noqa: E402


def _reversing(machine, axis, n=90):
    t = np.arange(n) * machine.te
    x = 2.0 * np.sin(np.linspace(0, 7, n))  # three reversals
    cols = {c: np.zeros(n) for c in oga_rs.AXES}
    cols[axis] = x
    return x, pl.DataFrame({"t": t, **cols})


@pytest.mark.parametrize(
    "variant,axis", [("regularised", "Y"), ("regularised", "A"), ("compensated", "Z"), ("compensated", "Y")]
)
def test_rust_equals_python_reference_for_each_variant(machine, variant, axis):
    """Both laws and the compensation pulse: the Rust drive equals the plain-Python one
    (same equations, same order of operations) to 1e-12 mm."""
    m = machine.with_friction(variant).with_values(
        {f"axes.{axis}.friction_compensation.amplitude": 1.5, f"axes.{axis}.friction_compensation.decay": 0.01}
    )
    x, sp = _reversing(m, axis)
    n = x.size
    kp = np.full(n, 1.2)
    r = oga_rs.simulate(m, sp, kp={axis: kp}, kf={axis: 0.9}, axes=(axis,))
    ref = ReferenceDrive(m, axis, m.te).simulate(x, kp, np.full(n, 0.9), np.ones(n))
    np.testing.assert_allclose(r[axis].to_numpy(), ref, rtol=0, atol=1e-12)
    # Not vacuous: the variant changes the response against stiction without compensation.
    base = oga_rs.simulate(machine, sp, kp={axis: kp}, kf={axis: 0.9}, axes=(axis,))
    assert np.abs(base[axis].to_numpy() - ref).max() > 1e-6


def test_default_is_stiction_without_compensation(machine):
    assert Machine.mikron_ucp710(friction="stiction") == machine
    for a in oga_rs.AXES:
        assert machine.axis(a)["friction"]["law"] == "stiction"
        assert machine.axis(a)["friction_compensation"]["enabled"] is False
    comp = machine.with_friction("compensated")
    assert all(comp.axis(a)["friction_compensation"]["enabled"] for a in oga_rs.AXES)
    assert Machine.mikron_ucp710(friction="regularised") == machine.with_friction("regularised")


def test_bad_friction_parameters_are_named(machine):
    """A negative (or zero) time constant and a band <= 0 are refused, naming the field."""
    with pytest.raises(ValueError, match=r"axes\.Y\.friction_compensation\.decay"):
        machine.with_values({"axes.Y.friction_compensation.decay": -0.01})
    with pytest.raises(ValueError, match=r"axes\.Z\.friction_compensation\.decay"):
        machine.with_values({"axes.Z.friction_compensation.decay": 0.0})
    for band in (0.0, -0.01):
        with pytest.raises(ValueError, match=r"axes\.A\.friction\.band"):
            machine.with_values({"axes.A.friction.band": band})
    with pytest.raises(ValueError, match=r"axes\.Y\.friction_compensation\.amplitude"):
        machine.with_values({"axes.Y.friction_compensation.amplitude": -1.0})
    with pytest.raises(ValueError, match="compensated"):
        machine.with_friction("on")
    with pytest.raises(ValueError, match="coulomb"):
        machine.with_values({"axes.Y.friction.law": "coulomb"})
    with pytest.raises(ValueError, match="wrong kind"):
        machine.with_values({"axes.Y.friction.law": True})
    assert machine.with_values({"axes.Y.friction.law": "regularised"}).axis("Y")["friction"]["law"] == "regularised"


def test_circle_reverses_each_axis_twice_at_feed(machine):
    sp = circle_setpoints(machine, ("Y", "Z"))
    for a in ("Y", "Z"):
        assert len(reversal_instants(sp[a].to_numpy())) == 2, a
    v = np.hypot(np.diff(sp["Y"].to_numpy()), np.diff(sp["Z"].to_numpy())) / machine.te
    assert v.max() == pytest.approx(3000.0 / 60.0, rel=1e-3)  # 3 m/min on the circle


def test_compensation_reduces_the_quadrant_glitch(machine):
    """The tuned compensation of the machine file (fixtures/calibration/tune_friction_compensation.py)
    removes most of the reversal glitch on the Y-Z circle at 3 m/min: the peak of the error friction
    adds after a reversal drops by at least 60 % on Y and on Z (the report gives the exact figures)."""
    sp = circle_setpoints(machine, ("Y", "Z"))
    comp = machine.with_friction("compensated")
    for a in ("Y", "Z"):
        off = reversal_glitch(machine, sp, a).glitch
        on = reversal_glitch(comp, sp, a).glitch
        assert off > 1e-3  # a real glitch (> 1 µm) to remove
        assert on < 0.4 * off, (a, off, on)
