"""Admissible K^F,max (thesis §2.3.5, (2.41)–(2.43), Table 3.1) and the
global-gain bound (4.4)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs.constraints import KINDS, global_gain_max, kf_max, reversal_instants, utilisation

M = oga_rs.Machine.mikron_ucp710()


@pytest.fixture(scope="module")
def part():
    """The planned thesis-like part, first 500 samples (6 ms) to keep tests fast."""
    sp = oga_rs.plan(M, oga_rs.read_toolpath("fixtures/parts/thesis_like_yza.cl"), feed=3.0)
    return sp.head(500)


def _split(sp, axis, kp, kf, friction):
    """Worst utilisation (v, a, j, i, di) away from the reversal instants, at them
    (v, a, j), and over all samples, recomputed from oga_rs.simulate +
    utilisation + the NumPy reversal mask (independent of the core's streaming rule)."""
    r = oga_rs.simulate(M, sp, kp={axis: kp}, kf={axis: kf}, axes=(axis,), friction=friction)
    u = utilisation(M, r, axes=[axis])
    per = np.column_stack([u[f"{axis}_{k}_util"].to_numpy() for k in KINDS])
    rev = reversal_instants(r[axis].to_numpy(), M.te, kp)
    regular = np.concatenate([per[~rev, :3].max(axis=0, initial=0.0), per[:, 3:].max(axis=0)])
    reversal = per[rev, :3].max(axis=0, initial=0.0)
    return regular, reversal, per.max(axis=0), int((per[rev, :3] > 1.0).any(axis=1).sum())


def _violates(cand, base, tol=1e-9):
    """The rule of rust/src/constraints.rs split_violation, restated."""
    (cr, cv), (br, bv) = cand[:2], base[:2]
    bad = cr > np.maximum(br, 1.0) * (1 + tol)
    bad[:3] |= (bv <= 1.0) & (cv > np.maximum(bv, 1.0) * (1 + tol))
    return bad


@pytest.mark.parametrize("friction", [False, True])
def test_kf_max_is_admissible_and_next_step_is_not(part, friction):
    """(2.42) with the reversal rule, cross-checked against oga_rs.simulate +
    oga_rs.constraints.utilisation + reversal_instants: at kf_max no constraint
    violates the rule against K^F = 0, at kf_max + step the binding one does."""
    kps = [1.0, 2.0]
    value, tab = kf_max(M, part, "Y", kp_values=kps, kf_step=0.02, friction=friction, search="scan")
    assert value == pytest.approx(tab["kf_max"].min())
    for row in tab.iter_rows(named=True):
        base = _split(part, "Y", row["kp"], 0.0, friction)
        assert np.allclose(base[2], [row[f"base_{k}_util"] for k in KINDS], rtol=1e-9)
        assert np.allclose(base[1], [row[f"base_reversal_{k}_util"] for k in KINDS[:3]], rtol=1e-9)
        assert base[3] == row["base_reversal_violations"]
        at_max = _split(part, "Y", row["kp"], row["kf_max"], friction)
        assert not _violates(at_max, base).any()
        assert at_max[3] == row["reversal_violations"]
        if row["binding"] is not None:
            nxt = _split(part, "Y", row["kp"], row["kf_max"] + 0.02, friction)
            assert _violates(nxt, base)[KINDS.index(row["binding"])]


def test_friction_makes_k_f_zero_infeasible_at_reversals_only(part):
    """DIGEST: stick–slip jerk spikes exceed J^max even at K^F = 0; without friction they
    do not. With friction they all sit at reversal instants (the start from rest here)."""
    _, with_fr = kf_max(M, part, "Y", kp_values=[1.2], kf_step=0.05, friction=True)
    _, without = kf_max(M, part, "Y", kp_values=[1.2], kf_step=0.05, friction=False)
    assert with_fr["base_j_util"][0] > 1.0
    assert with_fr["base_reversal_j_util"][0] == with_fr["base_j_util"][0]
    assert with_fr["base_reversal_violations"][0] > 0
    assert without["base_j_util"][0] < 1.0 and without["base_reversal_violations"][0] == 0


@pytest.fixture(scope="module")
def whole_part():
    """The FIR-planned part (method="fir", 1624 samples): the time-optimal LP plan
    (836 samples) keeps Y and A at J^max along most of the part, which leaves no
    headroom for any K^F > 0 (see test_time_optimal_plan_leaves_no_kf_headroom)."""
    return oga_rs.plan(M, oga_rs.read_toolpath("fixtures/parts/thesis_like_yza.cl"), feed=3.0, method="fir")


def test_time_optimal_plan_leaves_no_kf_headroom(whole_part):
    """(2.42)-(2.43) on the time-optimal (jerk-limited LP) plan of the part: Y and A
    setpoints sit at J^max wherever the LP's jerk rows bind, so K^F that brings the
    response toward the reference overshoots J^max at once (Fig 2.12) and
    K^F,max = 0 at K^P,max, with and without friction; the FIR plan, which
    spends the jerk budget less fully, leaves K^F,max > 0 on A."""
    fast = oga_rs.plan(M, oga_rs.read_toolpath("fixtures/parts/thesis_like_yza.cl"), feed=3.0)
    assert fast.height < whole_part.height
    for axis in ("Y", "A"):
        for friction in (True, False):
            v, _ = kf_max(M, fast, axis, friction=friction)
            assert v == 0.0, (axis, friction, v)
    assert kf_max(M, whole_part, "A", friction=True)[0] > 0.0


@pytest.mark.parametrize("axis", ["Y", "A"])
def test_table_3_1_kf_max_is_positive_with_friction_and_matches_the_frictionless_one(whole_part, axis):
    """Table 3.1 gets K^F,max = 1.08 (Y) and 1.52 (A) > 0 on a model with friction.
    Holding the stick–slip spikes at reversals and at the start from rest (4 to 13
    J^max at K^F = 0, varying without trend with K^F) against the candidates gave
    K^F,max = 0 for both (issue 5); with the reversal rule every K^P of the grid
    gets a positive K^F,max within 0.02 of the frictionless one."""
    v_fr, t_fr = kf_max(M, whole_part, axis, friction=True)
    v_no, t_no = kf_max(M, whole_part, axis, friction=False)
    assert v_fr > 0.0
    assert (t_fr["kf_max"].to_numpy() > 0.0).all()
    np.testing.assert_allclose(t_fr["kf_max"].to_numpy(), t_no["kf_max"].to_numpy(), atol=0.02 + 1e-12)
    assert (t_fr["base_reversal_j_util"].to_numpy() > 1.0).all()
    assert (t_fr["base_reversal_violations"].to_numpy() > 0).all()


def test_y_reference_jerk_is_at_j_max_so_k_f_max_is_small(whole_part):
    """Why K_Y^F,max (0.04 at K^P = 3.4) is far below Table 3.1's 1.08: the planned Y
    setpoints of the thesis-like part already reach 98 % of J^max = 5 m/s^3 (Table 2.2),
    so K^F that brings the response near the reference overshoots the limit (Fig 2.12)."""
    x = whole_part["Y"].to_numpy()
    j_ref = np.abs(np.diff(x, 3)).max() / M.te**3 / 1000.0
    assert 0.95 * 5.0 < j_ref <= 5.0 * (1 + 1e-9)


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
