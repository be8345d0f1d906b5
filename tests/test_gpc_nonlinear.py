"""GPC (RST) position controller in the nonlinear axis (thesis Ch.4 §3,
Fig 4.14, Fig 4.15), design (4.11) from (4.10) with Table 4.5."""

from __future__ import annotations

import json
from functools import reduce
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import gpc, linear

ROOT = Path(__file__).parent.parent
EXP = json.loads((ROOT / "fixtures/expected/gpc_4_11.json").read_text())
M410 = json.loads((ROOT / "fixtures/expected/linear_models.json").read_text())["eq_4_10"]
A, B = np.array(M410["a"]), np.array(M410["b"])
AI = linear.force_integrator(A, "ls")  # exact integrator: R(1) = T(1)
C = reduce(np.convolve, EXP["design"]["c_factors"])
M = oga_rs.Machine.mikron_ucp710()
RST_Y = gpc.design(AI, B, C, 1, 12, 1, 0.0002)  # λ_Y* of Table 4.5
RST_Z = gpc.design(AI, B, C, 1, 12, 1, 0.001)  # λ_Z* of Table 4.5


@pytest.fixture(scope="module")
def sp1ms():
    return oga_rs.plan(M, oga_rs.read_toolpath(ROOT / "fixtures/parts/thesis_like_yz_3axis.cl"), feed=3.0, te=0.001)


def _frame(w, axis="Y", base=10.0, te=0.001):
    t = np.arange(w.size) * te
    z = np.zeros_like(t)
    cols = {"t": t, "X": z, "Y": z, "Z": z, "A": z, "C": z}
    cols[axis] = base + w
    return pl.DataFrame(cols)


@pytest.mark.parametrize("friction", [True, False])
def test_closed_loop_stable_and_tracks_on_the_3_axis_part(sp1ms, friction):
    """(4.11) design in the nonlinear Y/Z drives at 1 ms: bounded error, small final error."""
    r = gpc.simulate_nonlinear(M, sp1ms, {"Y": RST_Y, "Z": RST_Z}, friction=friction)
    ref = oga_rs.simulate(M, sp1ms, axes=("Y", "Z"))
    assert r.columns == ref.columns
    for a in ("Y", "Z"):
        e = r[f"{a}_err"].to_numpy()
        assert np.all(np.isfinite(e))
        assert np.abs(e).max() < 0.05  # mm: bounded (measured ≤ 0.03 mm)
        assert abs(e[-1]) < 0.002  # mm: final error (measured ≤ 1.4 µm)
        assert np.all(np.isnan(r[f"kp_{a}"].to_numpy())) and np.all(r[f"kg_{a}"].to_numpy() == 1.0)
        # After the end the setpoint is held: the command settles.
        assert abs(r[f"{a}_cmd"][-1]) < 1.0


@pytest.mark.parametrize("kind, tol", [("smooth", 0.01), ("step", 0.06)])
def test_close_to_the_linear_rst_loop_without_friction(kind, tol):
    """Friction off, small motion of the Y axis: the nonlinear RST loop follows the
    linear RST closed loop on (4.10) (with A(1) = 0) within `tol` of the motion
    amplitude (max over samples; measured 0.24 % smooth 0.2 mm, 4.1 % step 10 µm)."""
    n = 600
    k = np.arange(n)
    if kind == "step":
        w = np.where(k >= 50, 0.01, 0.0)
    else:
        s = np.clip((k * 0.001 - 0.05) / 0.2, 0.0, 1.0)
        w = 0.2 * s * s * (3 - 2 * s)
    r = gpc.simulate_nonlinear(M, _frame(w), RST_Y, axes=("Y",), friction=False)
    y_nl = r["Y"].to_numpy() - 10.0
    y_lin, _ = gpc.simulate(RST_Y, AI, B, w)
    assert np.abs(y_nl - y_lin).max() < tol * np.abs(w).max()
    assert y_nl[-1] == pytest.approx(w[-1], abs=1e-6 * abs(w[-1]) + 1e-9)


def test_global_gain_after_the_controller():
    """K^global multiplies the controller output: U = K^global·u (Fig 4.15);
    kglobal = 1 is the plain RST loop, and a schedule is accepted."""
    n = 400
    s = np.clip((np.arange(n) * 0.001 - 0.02) / 0.2, 0.0, 1.0)
    sp = _frame(0.5 * s * s * (3 - 2 * s))
    r1 = gpc.simulate_nonlinear(M, sp, RST_Y, axes=("Y",), kglobal=1.0)
    r2 = gpc.simulate_nonlinear(M, sp, RST_Y, axes=("Y",), kglobal={"Y": np.ones(n)})
    assert r1.equals(r2)
    r3 = gpc.simulate_nonlinear(M, sp, RST_Y, axes=("Y",), kglobal=1.2)
    assert r3["kg_Y"][0] == 1.2
    assert not np.array_equal(r1["Y"].to_numpy(), r3["Y"].to_numpy())
    # The first command is K^global·u_0 with u_0 from T alone (y_0 = w_0).
    assert r3["Y_cmd"][0] == pytest.approx(1.2 * r1["Y_cmd"][0], rel=1e-12)


def test_p_ffw_is_unchanged(sp1ms):
    """The P+FFW path is the existing one (bit-identical tests live in Rust);
    running the RST path in between does not change it."""
    a = oga_rs.simulate(M, sp1ms, axes=("Y", "Z"))
    gpc.simulate_nonlinear(M, sp1ms, RST_Y)
    b = oga_rs.simulate(M, sp1ms, axes=("Y", "Z"))
    assert a.equals(b)


def _bad(**kw):
    base = dict(r=RST_Y.r, s=RST_Y.s, t=RST_Y.t, t_first_power=RST_Y.t_first_power)
    return gpc.RST(**(base | kw))


@pytest.mark.parametrize(
    "rst, match",
    [
        (_bad(r=np.array([])), "empty"),
        (_bad(t=np.array([])), "empty"),
        (_bad(s=np.array([np.nan, 1.0])), "not finite"),
        (_bad(t=np.array([1.0, np.inf])), "not finite"),
        (_bad(s=np.array([0.0, 1.0])), r"s\[0\] = 0"),
    ],
)
def test_bad_rst_is_a_value_error(rst, match):
    sp = _frame(np.zeros(10))
    with pytest.raises(ValueError, match=match):
        gpc.simulate_nonlinear(M, sp, rst, axes=("Y",))


def test_bad_arguments():
    sp = _frame(np.zeros(10))
    with pytest.raises(ValueError, match="no controller"):
        gpc.simulate_nonlinear(M, sp, {"Y": RST_Y}, axes=("Y", "Z"))
    with pytest.raises(ValueError, match="RST"):
        gpc.simulate_nonlinear(M, sp, "rst", axes=("Y",))
    with pytest.raises(ValueError, match="kglobal"):
        gpc.simulate_nonlinear(M, sp, RST_Y, axes=("Y",), kglobal=-1.0)
    with pytest.raises(ValueError, match="unknown axis"):
        gpc.simulate_nonlinear(M, sp, RST_Y, axes=("Q",))
