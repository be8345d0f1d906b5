"""Best λ of the GPC reference response on the nonlinear loop (thesis Ch.4 §3.3.2,
Table 4.5: λ over [0.0001 : 0.0001 : 0.01], smallest mean |ε_C|, (2.28) respected)."""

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
AI = linear.force_integrator(np.array(M410["a"]), "ls")
B = np.array(M410["b"])
C = reduce(np.convolve, EXP["design"]["c_factors"])  # Table 4.5
M = oga_rs.Machine.mikron_ucp710()
# (4.10) for both axes: the thesis prints no Z model at 1 ms (the search takes any per-axis model).
MODELS = {"Y": (AI, B), "Z": (AI, B)}


@pytest.fixture(scope="module")
def sp1ms():
    # FIR plan (2479 samples): on the time-optimal LP plan (2390) the Y setpoints sit
    # at J^max where the jerk rows bind and every λ's response exceeds it, so no λ
    # is admissible (the search then says so by name).
    return oga_rs.plan(
        M, oga_rs.read_toolpath(ROOT / "fixtures/parts/thesis_like_yz_3axis.cl"), feed=3.0, te=0.001, method="fir"
    )


@pytest.fixture(scope="module")
def best(sp1ms):
    return gpc.best_lambda(M, sp1ms, MODELS, C, 1, 12, 1)


def _eps(sp, lam_y, lam_z):
    rst = {"Y": gpc.design(AI, B, C, 1, 12, 1, lam_y), "Z": gpc.design(AI, B, C, 1, 12, 1, lam_z)}
    resp = gpc.simulate_nonlinear(M, sp, rst, axes=("Y", "Z"))
    return oga_rs.contour_summary(oga_rs.contour_error(M, sp, resp, tool=oga_rs.Tool.ball(5.0), tilt_deg=0.0))[
        "mean_abs_um"
    ]


def test_candidates_are_the_thesis_grid_filtered_by_2_28(best):
    """Ch.4 §3.3.2: 100 λ per axis; only those whose RST loop has GM >= 15 dB and
    PM >= 70 deg (2.28) are candidates (margins as gpc.lambda_sweep gives them)."""
    cand = best.candidates
    sweep = gpc.lambda_sweep(AI, B, C, 1, 12, 1)
    for axis in ("Y", "Z"):
        rows = cand.filter(cand["axis"] == axis)
        np.testing.assert_array_equal(rows["lam"].to_numpy(), gpc.THESIS_LAMBDA_GRID)
        meets = (sweep["gm_db"].to_numpy() >= 15.0) & (sweep["pm_deg"].to_numpy() >= 70.0) & sweep["stable"].to_numpy()
        np.testing.assert_array_equal(rows["stable_ok"].to_numpy(), meets)
        assert 0 < meets.sum() < 100  # (2.28) binds: large λ lose the gain margin
        # Table 4.5's λ_Y* = 0.0002 and λ_Z* = 0.001 meet (2.28) on (4.10) too.
        assert rows["stable_ok"][1] and rows["stable_ok"][9]  # λ = 0.0002, 0.001
    for axis, lam in best.lam.items():
        row = cand.filter((pl.col("axis") == axis) & ((pl.col("lam") - lam).abs() < 1e-12))
        assert row["stable_ok"][0] and row["limits_ok"][0] and row["worst_util"][0] <= 1.0


def test_best_pair_is_the_minimum_of_the_joint_simulations(best, sp1ms):
    """The per-axis simulation + combination equals simulating the pair jointly
    (ARCHITECTURE.md), and no other admissible pair, among them Table 4.5's
    (λ_Y, λ_Z) = (0.0002, 0.001), has a smaller mean |ε_C| (3.4)."""
    direct = oga_rs.contour_summary(
        oga_rs.contour_error(M, sp1ms, best.response, tool=oga_rs.Tool.ball(5.0), tilt_deg=0.0)
    )["mean_abs_um"]
    assert direct == pytest.approx(best.mean_abs_um, rel=1e-9)
    assert _eps(sp1ms, best.lam["Y"], best.lam["Z"]) == pytest.approx(best.mean_abs_um, rel=1e-9)
    ok = best.candidates.filter(best.candidates["limits_ok"].fill_null(False))
    lam_y = ok.filter(ok["axis"] == "Y")["lam"].to_numpy()
    lam_z = ok.filter(ok["axis"] == "Z")["lam"].to_numpy()
    assert best.evaluations == lam_y.size * lam_z.size
    rng = np.random.default_rng(5)
    pairs = [(0.0002, 0.001)] + [(float(rng.choice(lam_y)), float(rng.choice(lam_z))) for _ in range(4)]
    for ly, lz in pairs:
        assert _eps(sp1ms, ly, lz) >= best.mean_abs_um * (1 - 1e-9), (ly, lz)


def test_bad_input(sp1ms):
    head = sp1ms
    with pytest.raises(ValueError, match="models"):
        gpc.best_lambda(M, head, {}, C)
    with pytest.raises(ValueError, match=r"no λ .*\(2\.28\)"):
        gpc.best_lambda(M, head, {"Y": (AI, B)}, C, lams=[0.0001, 0.0002], gm_db=80.0)
    with pytest.raises(ValueError, match="max_evaluations"):
        gpc.best_lambda(M, head, MODELS, C, lams=[0.0001, 0.0002, 0.0003], max_evaluations=4)
    with pytest.raises(ValueError, match="n2"):
        gpc.best_lambda(M, head, {"Y": (AI, B)}, C, n1=5, n2=2, lams=[0.0001])
