"""Feedrate planning (thesis §1.2.4, §1.4, (1.11), (1.27)): every sample checked
by the finite differences (2.30) against V^max, A^max, J^max of Table 2.2."""

import math
from pathlib import Path as _Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs.planning import SETPOINT_COLUMNS, utilisation

M = oga_rs.Machine.mikron_ucp710()


def path(xyz, u=None, feed=None):
    xyz = np.asarray(xyz, dtype=float)
    n = len(xyz)
    u = np.tile([0.0, 0.0, 1.0], (n, 1)) if u is None else np.asarray(u, dtype=float)
    return pl.DataFrame(
        {
            "block": np.arange(n),
            "line": np.arange(n) * 10 + 100,
            "x": xyz[:, 0],
            "y": xyz[:, 1],
            "z": xyz[:, 2],
            "i": u[:, 0],
            "j": u[:, 1],
            "k": u[:, 2],
            "feed": pl.Series(feed if feed is not None else [None] * n, dtype=pl.Float64),
        }
    )


def diffs(sp, te):
    """(2.30) with the machine at rest before the first and after the last sample."""
    q = sp.select("X", "Y", "Z", "A", "C").to_numpy()
    q = np.vstack([q[:1]] * 3 + [q] + [q[-1:]] * 3)
    v = np.diff(q, axis=0) / te
    a = np.diff(v, axis=0) / te
    j = np.diff(a, axis=0) / te
    return v, a, j


def assert_limits(sp, te=M.te, feed=3.0):
    v, a, j = diffs(sp, te)
    for n, name in enumerate("XYZAC"):
        ax = M.axis(name)
        if ax["kind"] == "linear":
            vm, am, jm = ax["limits"]["v_max"] * 1000 / 60, ax["limits"]["a_max"] * 1000, ax["limits"]["j_max"] * 1000
        else:
            vm, am, jm = (
                ax["limits"]["v_max"] * 6.0,
                math.degrees(ax["limits"]["a_max"]),
                math.degrees(ax["limits"]["j_max"]),
            )
        tol = 1 + 1e-9
        assert np.abs(v[:, n]).max() <= vm * tol, f"{name} velocity"
        assert np.abs(a[:, n]).max() <= am * tol, f"{name} acceleration"
        assert np.abs(j[:, n]).max() <= jm * tol, f"{name} jerk"
    assert sp["feed"].max() <= feed * (1 + 1e-9)
    # starts and ends at rest: first sample s = 0, no motion before/after
    assert sp["s"][0] == 0.0 and sp["feed"][0] == 0.0
    s = sp["s"].to_numpy()
    assert np.all(np.diff(s) >= -1e-12)
    tab = utilisation(M, sp, te)
    assert tab.height == 5
    assert (
        (tab["v_ratio"] <= 1 + 1e-9).all() and (tab["a_ratio"] <= 1 + 1e-9).all() and (tab["j_ratio"] <= 1 + 1e-9).all()
    )


def test_columns_and_sampling():
    sp = oga_rs.plan(M, path([[0, 0, 0], [0, 50, 0]]))
    assert tuple(sp.columns) == SETPOINT_COLUMNS
    t = sp["t"].to_numpy()
    np.testing.assert_allclose(np.diff(t), M.te, rtol=1e-12)
    assert sp["s"][-1] == pytest.approx(50.0, abs=1e-9)


@pytest.mark.parametrize("direction", [(0, 1, 0), (1, 0, 0), (0, 0, 1), (1, 1, 1)])
def test_straight_lines(direction):
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    sp, rep = oga_rs.plan(M, path([[0, 0, 0], list(80 * d)]), feed=3.0, return_report=True)
    assert_limits(sp)
    # cruise at F_prog on a long line, and within 1.3x of the V/A lower bound
    assert sp["feed"].max() == pytest.approx(3.0, rel=1e-6)
    assert rep.ratio < 1.3, rep


def test_sharp_corner_is_an_exact_stop():
    sp, rep = oga_rs.plan(M, path([[0, 0, 0], [0, 30, 0], [0, 30, 30]]), return_report=True)
    assert_limits(sp)
    assert rep.stops == 1
    s = sp["s"].to_numpy()
    assert np.sum(np.abs(s - 30.0) < 1e-12) >= 3  # dwell: no (2.30) window spans the corner


def test_arc_in_many_blocks():
    th = np.linspace(0, math.pi, 2000)
    xyz = np.stack([20 * np.cos(th), 20 * np.sin(th), np.zeros_like(th)], axis=1)
    sp, rep = oga_rs.plan(M, path(xyz), feed=3.0, return_report=True)
    assert_limits(sp)
    assert rep.stops == 0


def test_five_axis_path_a_and_c_move():
    t = np.linspace(0, 1, 600)
    a = np.radians(-10 - 20 * t)
    c = np.radians(120 * t)
    u = np.stack([np.sin(a) * np.sin(c), np.sin(a) * np.cos(c), np.cos(a)], axis=1)
    xyz = np.stack([30 * t, 10 * np.sin(2 * t), 3 * t], axis=1)
    sp = oga_rs.plan(M, path(xyz, u), feed=2.0)
    assert_limits(sp, feed=2.0)
    assert sp["A"].max() - sp["A"].min() > 19 and sp["C"].max() - sp["C"].min() > 119


def test_per_block_feed():
    df = path([[0, 0, 0], [0, 40, 0], [0, 80, 0]], feed=[None, 1.0, None])
    sp = oga_rs.plan(M, df, feed=3.0)
    assert_limits(sp)
    first = sp.filter(pl.col("s") < 38)
    assert first["feed"].max() <= 1.0 + 1e-9
    assert sp["feed"].max() > 2.5


def test_te_option_one_ms():
    sp = oga_rs.plan(M, path([[0, 0, 0], [0, 20, 5]]), te=0.001)
    assert_limits(sp, te=0.001)
    np.testing.assert_allclose(np.diff(sp["t"].to_numpy()), 0.001)


def test_bad_input_names_the_row():
    df = path([[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    with pytest.raises(ValueError, match=r"row 1.*line 110.*column y"):
        oga_rs.plan(
            M, df.with_columns(pl.when(pl.col("block") == 1).then(float("nan")).otherwise(pl.col("y")).alias("y"))
        )
    with pytest.raises(ValueError, match="at least 2 blocks"):
        oga_rs.plan(M, df.head(1))
    with pytest.raises(ValueError, match="zero-length"):
        oga_rs.plan(M, path([[1, 2, 3]] * 3))
    with pytest.raises(ValueError, match="lacks the column"):
        oga_rs.plan(M, df.drop("k"))
    with pytest.raises(ValueError, match=r"row 2.*feed"):
        oga_rs.plan(M, df.with_columns(pl.Series("feed", [None, 1.0, -1.0], dtype=pl.Float64)))
    bad_u = path([[0, 0, 0], [0, 1, 0], [0, 2, 0]], u=[[0, 0, 1], [0, 0, 1], [0, 0.5, 0.5]])
    with pytest.raises(ValueError, match="row 2"):
        oga_rs.plan(M, bad_u)
    unreachable = path([[0, 0, 0], [0, 1, 0], [0, 2, 0]], u=[[0, 0, 1], [0, 0, 1], [0, 0, -1]])
    with pytest.raises(ValueError, match="row 2"):
        oga_rs.plan(M, unreachable)


def test_report_lower_bound():
    sp, rep = oga_rs.plan(M, path([[0, 0, 0], [0, 100, 0]]), return_report=True)
    assert rep.n_samples == sp.height
    assert rep.cycle_time == pytest.approx((sp.height - 1) * M.te)
    assert 100 / 50 <= rep.lower_bound_time <= rep.cycle_time


# --- smooth interpolation and the bundled parts (fixtures/parts/README.md) ---


PARTS = _Path(__file__).resolve().parent.parent / "fixtures" / "parts"
BUNDLED = ("thesis_like_yza", "thesis_like_yz_3axis", "freeform_5axis")


def _plan_part(name, te, **kw):
    tp = oga_rs.read_toolpath(PARTS / f"{name}.cl")
    return oga_rs.plan(M, tp, feed=3.0, te=te, return_report=True, **kw)


@pytest.mark.parametrize("te", [0.006, 0.001])
@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_parts_respect_every_limit(name, te):
    """Every sample of every bundled part, by the (2.30) differences (machine at
    rest before and after), within V^max, A^max, J^max of Table 2.2 and F_prog;
    the smooth path stays within the CAM chordal tolerance (1e-4 mm, App. B) of
    the block chords, up to 2e-4 mm (the natural spline ends)."""
    sp, rep = _plan_part(name, te)
    assert_limits(sp, te=te)
    assert rep.interpolation == "spline" and rep.stops == 0 and rep.linear_segments == 0
    assert 0 < rep.max_deviation <= 2e-4
    assert rep.n_samples >= math.ceil(rep.lower_bound_time / te)


def test_thesis_like_yza_fir_only_sample_count():
    """thesis_like_yza at Te = 6 ms with the FIR candidates only
    (method="fir"). Regression band: 1200-1800 samples (measured 1624, 9.74 s,
    2.6x the V/A lower bound 3.70 s): the A axis (J^max = 5*2pi rad/s^3,
    V^max = 15 rpm at |dA/ds| up to 5 deg/mm) and Y's J^max = 5 m/s^3 bind,
    and a FIR spends its jerk budget evenly."""
    sp, rep = _plan_part("thesis_like_yza", 0.006, method="fir")
    assert 1200 <= rep.n_samples <= 1800, rep
    assert rep.lp_sections == 0
    moving = [c for c in "XYZAC" if float(sp[c].max() - sp[c].min()) > 1e-9]
    assert moving == ["Y", "Z", "A"]


def test_thesis_like_yza_thesis_band():
    """Thesis §3 / Fig 3.1: 852 samples at Te = 6 ms with VPOp. The
    jerk-limited LP (method="auto") gives 836 (5.01 s, 1.35x the V/A-only
    bound 3.70 s; the issue's 1.3x target is not met on this part); band
    700-1100, every sample within the limits by (2.30)."""
    sp, rep = _plan_part("thesis_like_yza", 0.006)
    assert 700 <= rep.n_samples <= 1100, rep
    assert rep.sections == 1 and rep.lp_sections == 1
    assert_limits(sp, te=0.006)


def test_method_option():
    """ "auto" keeps the FIR candidates too, so it never needs more samples
    than "fir"; a bad method is refused by name."""
    _, auto = _plan_part("thesis_like_yz_3axis", 0.006)
    _, fir = _plan_part("thesis_like_yz_3axis", 0.006, method="fir")
    assert auto.n_samples <= fir.n_samples
    with pytest.raises(ValueError, match="method"):
        _plan_part("thesis_like_yz_3axis", 0.006, method="lp-only")


def test_thesis_like_yz_3axis_one_ms():
    """thesis_like_yz_3axis at Te = 1 ms (Ch.4 §3: 4965 samples with VPOp for
    the thesis's 3-axis part). On this part only Y, Z move and no limit binds
    for long: the plan is within 1.3x of the V/A-only lower bound (measured
    2390 samples with the LP, 2479 with FIRs only; bound 1.93 s), i.e. about
    half the thesis count; band 2000-3000. 4965 samples would be 2.6x the
    lower bound of this geometry."""
    sp, rep = _plan_part("thesis_like_yz_3axis", 0.001)
    assert 2000 <= rep.n_samples <= 3000, rep
    assert rep.ratio <= 1.3
    assert float(sp["A"].abs().max()) == 0.0 and float(sp["C"].abs().max()) == 0.0


@pytest.mark.parametrize("te", [0.006, 0.001])
def test_freeform_5axis_all_axes_move(te):
    """freeform_5axis: all five axes move, every limit respected (2.30), and the
    cycle time within 1.3x of the V/A lower bound (measured 1.04 at 6 ms,
    1.03 at 1 ms with the LP; 1.23 and 1.19 with FIRs only)."""
    sp, rep = _plan_part("freeform_5axis", te)
    assert_limits(sp, te=te)
    for c in "XYZAC":
        assert float(sp[c].max() - sp[c].min()) > 1.0, c
    assert rep.ratio <= 1.3, rep


def test_spline_beats_linear_on_cam_facets():
    """The G1 facets (sagitta ~1e-4 mm) give a (2.30) jerk ~8*sag/Te^3 with
    linear interpolation; the spline removes it: far fewer samples, both
    within every limit."""
    sp_l, rep_l = _plan_part("thesis_like_yza", 0.006, interpolation="linear")
    sp_s, rep_s = _plan_part("thesis_like_yza", 0.006)
    assert_limits(sp_l)
    assert rep_l.interpolation == "linear" and rep_l.max_deviation == 0.0
    assert rep_s.n_samples * 4 < rep_l.n_samples


def test_spline_keeps_corners_and_rejects_bad_mode():
    sp, rep = oga_rs.plan(M, path([[0, 0, 0], [0, 30, 0], [0, 30, 30]]), return_report=True)
    assert rep.corners == 1 and rep.stops == 1 and rep.max_deviation < 1e-12
    assert_limits(sp)
    with pytest.raises(ValueError, match="interpolation"):
        oga_rs.plan(M, path([[0, 0, 0], [0, 30, 0]]), interpolation="nurbs")
    # a long line next to a fine arc: the line is kept straight within tolerance
    th = np.linspace(0, 0.8, 60)
    xyz = np.vstack([[[-40, 0, 0]], np.stack([10 * np.sin(th), 10 * (1 - np.cos(th)), 0 * th], axis=1)])
    sp, rep = oga_rs.plan(M, path(xyz), return_report=True)
    assert_limits(sp)
    assert rep.max_deviation <= 5e-3


def test_spline_block_kept_linear_follows_the_programmed_tool_axis_slerp():
    """§1.2.4 (Fig 1.10): between two blocks of a tool-axis program the tool axis moves on
    the great circle of the block axes (slerp), the interpolation the plan's gate checks.
    A block the spline keeps linear (here: a reorientation of 7.28° between two corners,
    A 14° -> 10° while C turns 60° -> 90°) was joint-linear in A and C, 0.64° off the great
    circle at mid-block, and the default plan refused the program (gate 0.5°). Now every
    sample of that block has the slerp axis at its C_L fraction."""

    def u(a, c):
        a, c = math.radians(a), math.radians(c)
        return [math.sin(a) * math.sin(c), math.sin(a) * math.cos(c), math.cos(a)]

    u0, u1, u2 = u(0, 0), u(14, 60), u(10, 90)
    tp = path([[0, 0, 0], [10, 0, 0], [10, 10, 0]], u=[u0, u1, u2])
    sp, rep = oga_rs.plan(M, tp, feed=3.0, return_report=True)
    assert_limits(sp)
    assert rep.corners == 1 and rep.linear_segments >= 1
    w = oga_rs.kinematics.fkt(M, sp.select("X", "Y", "Z", "A", "C").to_numpy())
    on_block = (w[:, 1] > 1e-6) & (np.abs(w[:, 0] - 10.0) < 1e-6)
    assert on_block.sum() > 50
    a, b = np.array(u1), np.array(u2)
    theta = math.acos(float(a @ b))
    assert math.degrees(theta) == pytest.approx(7.28, abs=0.01)
    for cl_y, axis in zip(w[on_block, 1], w[on_block, 3:], strict=True):
        t = cl_y / 10.0
        want = (math.sin((1 - t) * theta) * a + math.sin(t * theta) * b) / math.sin(theta)
        # chord length of unit vectors = the angle (rad) to rounding; acos is blind near 1
        assert np.linalg.norm(axis - want) < 1e-9, (t, axis, want)
    # joint-linear A and C over that block would be this far off the great circle (0.64°)
    mid = u(12, 75)
    slerp_mid = (a + b) / np.linalg.norm(a + b)
    assert math.degrees(math.acos(float(np.array(mid) @ slerp_mid))) > 0.6


# --- feeds as programmed, rapids (issue 15 item 4, issue 16 item 5) ---


def _mp(motion, n):
    return pl.Series("motion", motion if motion is not None else ["feed"] * n, dtype=pl.Utf8)


def test_slow_block_feed_applies_to_that_block_only():
    """A 2 mm block at 0.3 m/min between two 40 mm blocks at 3 m/min: the slow
    feed holds on its block only, and the deceleration into it starts no
    earlier than the limits need. The time-optimal jerk-limited slow-down from
    3 to 0.3 m/min on Y (J^max = 5 m/s^3 at the 98 % planning margin; A^max not
    reached: a = sqrt(dv J) = 0.47 m/s^2) is a symmetric S-curve of
    2 sqrt(dv/J) = 0.19 s over (v0 + v1)/2 * 0.19 s = 5.3 mm; the speed may
    be below 3 m/min only within 8 mm of the slow block (a FIR over T_f drags
    F (T_f + 3 T_e) = up to 19 mm of the neighbours down)."""
    df = path([[0, 0, 0], [0, 40, 0], [0, 42, 0], [0, 82, 0]], feed=[None, 3.0, 0.3, 3.0])
    sp, rep = oga_rs.plan(M, df, feed=3.0, return_report=True)
    assert_limits(sp)
    s, f = sp["s"].to_numpy(), sp["feed"].to_numpy()
    on_slow = (s > 40.0 + 1e-9) & (s < 42.0 - 1e-9)
    assert f[on_slow].max() <= 0.3 * (1 + 1e-9)
    assert f[(s > 15.0) & (s < 40.0 - 8.0)].min() >= 0.99 * 3.0
    assert f[(s > 42.0 + 8.0) & (s < 82.0 - 15.0)].min() >= 0.99 * 3.0


def test_feed_argument_is_the_default_and_override_scales():
    """Block feeds are honoured (above and below ``feed``); ``feed`` fills the
    blocks without one; ``feed_override`` scales both, as a CNC override."""
    df = path([[0, 0, 0], [0, 60, 0], [0, 120, 0], [0, 180, 0]], feed=[None, 1.0, 4.5, None])
    for override in (None, 0.5):
        sp = oga_rs.plan(M, df, feed=3.0, feed_override=override)
        k = 1.0 if override is None else override
        s, f = sp["s"].to_numpy(), sp["feed"].to_numpy()
        assert_limits(sp, feed=4.5 * k)
        for lo, hi, fb in [(0, 60, 1.0), (60, 120, 4.5), (120, 180, 3.0)]:
            inside = (s > lo + 1e-9) & (s < hi - 1e-9)
            assert f[inside].max() <= fb * k * (1 + 1e-9)
            assert f[inside].max() >= 0.99 * fb * k  # the block reaches its feed
    with pytest.raises(ValueError, match="feed_override"):
        oga_rs.plan(M, df, feed_override=0.0)


def test_rapids_at_the_rapid_rate_with_exact_stops():
    """A 1 m/min cut, a 200 mm rapid along Y, a cut: the rapid runs at the
    machine's rapid rate, not at the cutting feed; the jerk-limited S-curve
    with J^max = 5 m/s^3 over 200 mm peaks at v with 2 v sqrt(v/J) = 200 mm,
    v = 22 m/min (A^max not reached). Stops at both changes between feed and
    rapid (three samples on the vertex); the ``motion`` column marks the
    rapid samples. A machine file with ``rapid = 10`` m/min on Y caps it."""
    xyz = [[0, 0, 0], [0, 10, 0], [0, 210, 0], [0, 220, 0]]
    df = path(xyz, feed=[None, 1.0, None, 1.0]).with_columns(_mp(["feed", "feed", "rapid", "feed"], 4))
    sp, rep = oga_rs.plan(M, df, feed=1.0, return_report=True)
    assert_limits(sp, feed=30.0)
    assert sp.schema["motion"] == pl.Utf8
    s, f = sp["s"].to_numpy(), sp["feed"].to_numpy()
    rapid = (sp["motion"] == "rapid").to_numpy()
    assert np.all(rapid == ((s > 10.0) & (s <= 210.0)))
    assert f[~rapid].max() <= 1.0 * (1 + 1e-9)
    assert 20.0 <= f[rapid].max() <= 30.0
    assert rep.stops == 2
    for v in (10.0, 210.0):
        assert np.sum(np.abs(s - v) < 1e-12) >= 3
    slow = M.with_values({f"axes.{a}.limits.rapid": 10.0 for a in "XYZ"})
    sp10 = oga_rs.plan(slow, df, feed=1.0)
    assert 9.0 <= sp10.filter(pl.col("motion") == "rapid")["feed"].max() <= 10.0 * (1 + 1e-9)
    # without a motion column every block is a feed move: the rapid block at `feed`
    sp_f = oga_rs.plan(M, df.drop("motion"), feed=1.0)
    assert (sp_f["motion"] == "feed").all() and sp_f["feed"].max() <= 1.0 * (1 + 1e-9)
    with pytest.raises(ValueError, match=r"row 2.*motion"):
        oga_rs.plan(M, df.with_columns(_mp(["feed", "feed", "link", "feed"], 4)))
