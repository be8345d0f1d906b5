"""Admissible K^F,max (thesis §2.3.5, (2.41)–(2.43), Table 3.1) and the
global-gain bound (4.4)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs.constraints import KINDS, global_gain_max, kf_max, utilisation

M = oga_rs.Machine.mikron_ucp710()


@pytest.fixture(scope="module")
def part():
    """The planned thesis-like part, first 500 samples (6 ms) to keep tests fast."""
    sp = oga_rs.plan(M, oga_rs.read_toolpath("fixtures/parts/thesis_like_yza.cl"), feed=3.0)
    return sp.head(500)


def _util(sp, axis, kp, kf, friction):
    r = oga_rs.simulate(M, sp, kp={axis: kp}, kf={axis: kf}, axes=(axis,), friction=friction)
    u = utilisation(M, r, axes=[axis])
    return np.array([u[f"{axis}_{k}_util"].max() for k in KINDS])


@pytest.mark.parametrize("friction", [False, True])
def test_kf_max_is_admissible_and_next_step_is_not(part, friction):
    """(2.42) with the relative rule, cross-checked against oga_rs.simulate +
    oga_rs.constraints.utilisation: at kf_max every constraint is within
    max(1, its utilisation at K^F = 0), at kf_max + step the binding one is not."""
    kps = [1.0, 2.0]
    value, tab = kf_max(M, part, "Y", kp_values=kps, kf_step=0.02, friction=friction, search="scan")
    assert value == pytest.approx(tab["kf_max"].min())
    for row in tab.iter_rows(named=True):
        base = _util(part, "Y", row["kp"], 0.0, friction)
        assert np.allclose(base, [row[f"base_{k}_util"] for k in KINDS], rtol=1e-9)
        bound = np.maximum(base, 1.0) * (1 + 1e-9)
        assert np.all(_util(part, "Y", row["kp"], row["kf_max"], friction) <= bound)
        if row["binding"] is not None:
            nxt = _util(part, "Y", row["kp"], row["kf_max"] + 0.02, friction)
            i = KINDS.index(row["binding"])
            assert nxt[i] > bound[i]


def test_friction_makes_k_f_zero_infeasible_so_the_relative_rule_applies(part):
    """DIGEST: stick–slip jerk spikes exceed J^max even at K^F = 0; without friction they do not."""
    _, with_fr = kf_max(M, part, "Y", kp_values=[1.2], kf_step=0.05, friction=True)
    _, without = kf_max(M, part, "Y", kp_values=[1.2], kf_step=0.05, friction=False)
    assert with_fr["base_j_util"][0] > 1.0
    assert without["base_j_util"][0] < 1.0


def test_bisect_equals_scan_without_friction_and_is_deterministic(part):
    kps = [0.9, 1.7, 2.5, 3.4]
    a = kf_max(M, part, "Y", kp_values=kps, kf_step=0.02, friction=False, search="scan")
    b = kf_max(M, part, "Y", kp_values=kps, kf_step=0.02, friction=False, search="bisect")
    c = kf_max(M, part, "Y", kp_values=kps, kf_step=0.02, friction=False, search="bisect")
    assert a[0] == b[0]
    assert a[1]["kf_max"].to_list() == b[1]["kf_max"].to_list()
    assert b[1].equals(c[1])


def test_default_grid_is_the_kp_range_step_0_1(part):
    _, tab = kf_max(M, part.head(100), "Z", kf_step=0.5, kf_limit=1.0, friction=False)
    lo, hi = M.kp_range("Z")
    assert tab["kp"].to_list() == pytest.approx(list(np.round(np.arange(lo, hi + 1e-9, 0.1), 10)))
    assert tab.columns[:3] == ["kp", "kf_max", "binding"]


def test_kf_limit_reached_gives_no_binding():
    t = np.arange(200) * 0.006
    sp = pl.DataFrame({"t": t, "X": 0 * t, "Y": 0 * t, "Z": 0.01 * np.sin(t), "A": 0 * t, "C": 0 * t})
    v, tab = kf_max(M, sp, "Z", kp_values=[1.0], kf_step=0.5, kf_limit=2.0, friction=False)
    assert v == 2.0 and tab["binding"][0] is None


def test_bad_input(part):
    with pytest.raises(ValueError, match="axis"):
        kf_max(M, part, "Q")
    with pytest.raises(ValueError, match="kf_step"):
        kf_max(M, part, "Y", kp_values=[1.0], kf_step=0.0)
    with pytest.raises(ValueError, match="kp_values"):
        kf_max(M, part, "Y", kp_values=[])
    with pytest.raises(ValueError, match="kp_values"):
        kf_max(M, part, "Y", kp_values=[1.0, -1.0])
    with pytest.raises(ValueError, match="search"):
        kf_max(M, part, "Y", kp_values=[1.0], search="grid")


def test_global_gain_max_4_4():
    """(4.4) with Table 3.1 and the best fixed gains of Table 3.2 (Y)."""
    assert global_gain_max(3.4, 1.08, 1.2, 0.9) == pytest.approx(min(3.4 / 1.2, 1.08 / 0.9))
    assert global_gain_max(3.4, 1.08, 1.2, 0.0) == pytest.approx(3.4 / 1.2)
    with pytest.raises(ValueError):
        global_gain_max(3.4, 1.08, 0.0, 0.9)
    with pytest.raises(ValueError):
        global_gain_max(float("nan"), 1.08, 1.2, 0.9)
