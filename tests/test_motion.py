"""The plan follows the program or says where it cannot: branch and winding
over the whole path, flips (error / retract), joint programs, rotary-only
moves, the tolerance gate (thesis §1.2: IKT of the A/C table,
u = (sin A sin C, sin A cos C, cos A); §1.2.4: slerp of the tool axis between
blocks). Fixtures: fixtures/toolpaths/make_motion_fixtures.py."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from oga_rs import Machine, PlanError, plan, read_toolpath
from oga_rs.io import read_gcode_joints
from oga_rs.kinematics import fkt, toolpath_from_joints

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures" / "toolpaths"


@pytest.fixture(scope="module")
def machine() -> Machine:
    return Machine.mikron_ucp710()


@pytest.fixture(scope="module")
def machine_c90() -> Machine:
    """The Mikron with its C table limited to [−90°, 90°]: the A <= 0 branch
    alone (A down to −120°) reaches every axis of flip_needed.cl but needs C
    beyond −90° there; the A >= 0 branch stops at A = 30°."""
    text = (ROOT / "fixtures" / "machines" / "mikron_ucp710.toml").read_text()
    text = text.replace("a_range = [-120.0, 30.0]", "a_range = [-120.0, 30.0]\nc_range = [-90.0, 90.0]", 1)
    return Machine.from_toml_text(text, source="mikron, C in [-90, 90]")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c = np.linalg.norm(np.cross(a, b), axis=1)
    return np.degrees(np.arctan2(c, np.sum(a * b, axis=1)))


def _joint_toolpath(machine: Machine, name: str) -> pl.DataFrame:
    j = read_gcode_joints(FIX / name)
    if "motion" not in j.columns:  # readers without the motion column: G0 has no feed
        j = j.with_columns(motion=pl.when(pl.col("feed").is_null()).then(pl.lit("rapid")).otherwise(pl.lit("feed")))
    return toolpath_from_joints(machine, j)


def test_fixtures_regenerate_byte_for_byte(tmp_path: Path) -> None:
    subprocess.run([sys.executable, str(FIX / "make_motion_fixtures.py"), "--out", str(tmp_path)], check=True)
    for p in tmp_path.iterdir():
        assert p.read_bytes() == (FIX / p.name).read_bytes(), p.name


def test_avoidable_flip_is_avoided(machine: Machine) -> None:
    # u_y from 0.2 to 0.6: the nearest-pose chain starts on A >= 0 and has to
    # flip at u_y = 0.5 (A = 30°, the end of the range): on the previous planner
    # the tool axis swung by 30.2° in one cutting block. The whole-path choice
    # takes A <= 0, C = 180° from the start.
    tp = read_toolpath(FIX / "flip_avoidable.cl")
    sp, rep = plan(machine, tp, feed=2.0, return_report=True, method="fir")
    assert sp["A"].max() <= 1e-9
    assert (sp["C"] - 180.0).abs().max() < 1e-6 or (sp["C"] + 180.0).abs().max() < 1e-6
    assert rep.cutting_deviation["axis_deg"] < 0.05, rep.cutting_deviation
    assert rep.cutting_deviation["cl_mm"] < 0.01
    assert (sp["motion"] == "feed").all()
    # every planned tool axis is within 0.05° of the programmed great circle
    u = fkt(machine, sp.select(list("XYZAC")).to_numpy())[:, 3:]
    prog = tp.select(["i", "j", "k"]).to_numpy()
    assert np.all(np.abs(u[:, 0]) < 1e-9)  # stays in the y-z plane
    s = u[:, 1]
    assert s.min() > prog[:, 1].min() - 1e-6 and s.max() < prog[:, 1].max() + 1e-6


def test_flip_not_needed_with_an_endless_table(machine: Machine) -> None:
    # On the Mikron as bundled (endless C) the A <= 0 branch covers flip_needed.cl
    # with C turning through −90° where the axis passes 3° from the vertical.
    tp = read_toolpath(FIX / "flip_needed.cl")
    sp, rep = plan(machine, tp, feed=2.0, return_report=True, method="fir")
    assert rep.retracts == 0 and rep.cutting_deviation["axis_deg"] < 0.5
    assert sp["A"].max() <= 1e-9


def test_unavoidable_flip_is_a_plan_error_naming_block_and_line(machine_c90: Machine) -> None:
    tp = read_toolpath(FIX / "flip_needed.cl")
    with pytest.raises(PlanError) as ei:
        plan(machine_c90, tp, feed=2.0)
    e = ei.value
    assert e.row is not None and e.block == tp["block"][e.row] and e.line == tp["line"][e.row]
    msg = str(e)
    assert f"block {e.block}" in msg and f"line {e.line}" in msg, msg
    assert "the A range [-120, 30]" in msg and "the C range [-90, 90]" in msg, msg
    assert "need A = " in msg, msg  # where the branch before the flip runs out
    assert 'flips="retract"' in msg and "lead/tilt" in msg, msg
    # the flip lies where both branches reach the axes (30° from the vertical)
    assert abs(tp["j"][e.row - 1]) <= 0.5 and abs(tp["j"][e.row]) <= 0.5


def test_unavoidable_flip_as_retract(machine_c90: Machine) -> None:
    machine = machine_c90
    tp = read_toolpath(FIX / "flip_needed.cl")
    sp, rep = plan(machine, tp, feed=2.0, return_report=True, flips="retract", method="fir")
    assert rep.retracts == 1 and rep.rotary_moves == 1
    motion = sp["motion"].to_numpy()
    assert set(motion) == {"feed", "retract"}
    clu = fkt(machine, sp.select(list("XYZAC")).to_numpy())
    # cutting samples follow the programmed path; the swing is non-cutting
    assert rep.cutting_deviation["axis_deg"] < 0.5 and rep.cutting_deviation["cl_mm"] < 0.01
    assert rep.non_cutting_deviation["axis_deg"] > 1.0
    # the retract backs off by the machine's clearance (10 mm) along the tool axis
    assert rep.non_cutting_deviation["cl_mm"] == pytest.approx(10.0, abs=1e-6)
    r = np.flatnonzero(motion == "retract")
    assert np.all(np.diff(r) == 1), "one retract, contiguous"
    swing = clu[r]
    far = np.linalg.norm(swing[:, :3] - swing[0, :3], axis=1)
    da = np.abs(np.diff(sp["A"].to_numpy()[r]))
    assert np.all(far[1:][da > 1e-9] > 10.0 - 1e-6), "the table turns only with the tool clear"
    # the retract keeps the tool axis while it moves along it
    assert _angle_deg(swing[:1, 3:], swing[-1:, 3:])[0] < 1e-6


def test_joint_program_keeps_its_winding(machine: Machine) -> None:
    tp = _joint_toolpath(machine, "joint_winding.nc")
    j = read_gcode_joints(FIX / "joint_winding.nc")
    sp, rep = plan(machine, tp, feed=1.5, return_report=True, method="fir")
    c = sp["C"].to_numpy()
    # the programmed C goes 0 → 40, +301.5 in a rapid, → 381.5, back to 0
    assert c.max() == pytest.approx(j["C"].max(), abs=1e-6)
    assert c.min() == pytest.approx(j["C"].min(), abs=1e-6)
    # the last sample is within 1e-4 mm of the path end (the planner's end rounding)
    assert c[-1] == pytest.approx(0.0, abs=1e-3) and sp["A"][-1] == pytest.approx(0.0, abs=1e-3)
    assert np.all((c >= j["C"].min() - 1e-9) & (c <= j["C"].max() + 1e-9))
    assert rep.cutting_deviation["axis_deg"] < 0.05
    # without the joint columns the "nearest" chain re-derives C: −18.5° instead of 341.5°
    sp2 = plan(machine, tp.drop(["A", "C"]), feed=1.5, method="fir")
    assert sp2["C"].min() < -10.0


def test_joint_program_off_its_tool_axis_is_named(machine: Machine) -> None:
    tp = _joint_toolpath(machine, "joint_winding.nc")
    tp = tp.with_columns(pl.when(pl.col("block") == 5).then(pl.col("A") + 2.0).otherwise(pl.col("A")).alias("A"))
    with pytest.raises(PlanError) as ei:
        plan(machine, tp, feed=1.5, method="fir")
    assert ei.value.block == 5 and "give a tool axis" in str(ei.value)
    assert f"line {tp['line'][5]}" in str(ei.value)


def test_rotary_only_moves_are_planned(machine: Machine) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tp = read_toolpath(FIX / "rotary_only.mpf")
    if "motion" not in tp.columns:
        tp = tp.with_columns(motion=pl.when(pl.col("feed").is_null()).then(pl.lit("rapid")).otherwise(pl.lit("feed")))
    sp, rep = plan(machine, tp, feed=1.2, return_report=True, method="fir")
    assert rep.rotary_moves == 3
    clu = fkt(machine, sp.select(list("XYZAC")).to_numpy())
    last = tp.select(list("xyzijk")).to_numpy()[-1]
    np.testing.assert_allclose(clu[-1], last, atol=1e-9)
    assert rep.cutting_deviation["axis_deg"] < 0.05
    # the reorientations are rapids; the samples of the last one keep C_L
    tail = sp.filter(pl.col("s") == sp["s"].max())
    assert (tail["motion"] == "rapid").all()


def test_rotary_only_moves_keep_the_rapid_rate(machine: Machine) -> None:
    # The rotary-only moves of rotary_only.mpf (A 5° -> -20° -> 0° -> 30°,
    # about 25° each) under Table 2.2's A limits peak near 1.875·ΔA/T with T
    # from the jerk bound, about 50 °/s (> 30 °/s); with the machine file's
    # A rapid rate at 5 rpm (30 °/s) they keep it, by (2.30) differences.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tp = read_toolpath(FIX / "rotary_only.mpf")
    if "motion" not in tp.columns:
        tp = tp.with_columns(motion=pl.when(pl.col("feed").is_null()).then(pl.lit("rapid")).otherwise(pl.lit("feed")))

    def peak_a_rate(m: Machine) -> float:
        sp = plan(m, tp, feed=1.2, method="fir")
        s, a = sp["s"].to_numpy(), sp["A"].to_numpy()
        still = np.diff(s) == 0.0  # samples pairs without C_L motion
        return float(np.max(np.abs(np.diff(a))[still]) / m.te)

    assert peak_a_rate(machine) > 30.0
    slow = machine.with_values({"axes.A.limits.rapid": 5.0})
    assert peak_a_rate(slow) <= 30.0 * (1 + 1e-9)


def test_joint_program_rotary_return(machine: Machine) -> None:
    # CAMWorks-style 3+2: orientation set by G0 A-30 C45, two setups, G0 A0 C0 at the end.
    tp = _joint_toolpath(machine, "camworks_like.nc")
    sp, rep = plan(machine, tp, feed=1.5, return_report=True, method="fir")
    assert sp["A"][-1] == pytest.approx(0.0, abs=1e-3) and sp["C"][-1] == pytest.approx(0.0, abs=1e-3)
    assert set(sp["motion"].unique().to_list()) == {"feed", "rapid"}
    assert rep.cutting_deviation["axis_deg"] < 1e-6  # 3+2: the axis is fixed on every cut


def test_gate_names_the_worst_block(machine: Machine) -> None:
    tp = read_toolpath(ROOT / "fixtures" / "parts" / "freeform_5axis.cl")
    _, rep = plan(machine, tp, feed=3.0, return_report=True, method="fir")
    d = rep.cutting_deviation
    assert d["axis_deg"] < 0.5 and d["cl_mm"] < 0.01
    assert d["axis_block"] is not None and d["axis_line"] == tp["line"][d["axis_row"]]
    with pytest.raises(PlanError) as ei:
        plan(machine, tp, feed=3.0, method="fir", axis_gate_deg=d["axis_deg"] / 2)
    assert ei.value.row == d["axis_row"], str(ei.value)
    assert "leaves the programmed one" in str(ei.value)
    # the message names the way to change the gate from a job file and the CLI too
    assert "[plan]" in str(ei.value) and "--axis-gate-deg" in str(ei.value)


def test_bad_options_are_named(machine: Machine) -> None:
    tp = read_toolpath(FIX / "flip_avoidable.cl")
    with pytest.raises(ValueError, match="flips"):
        plan(machine, tp, flips="swing")
    with pytest.raises(ValueError, match="motion"):
        plan(machine, tp.with_columns(motion=pl.lit("fly")))


@pytest.mark.parametrize("interpolation", ["spline", "linear"])
def test_joint_program_turns_c_on_the_pole(machine: Machine, interpolation: str) -> None:
    # A joint program that turns C by 90° while A = 0 (thesis §1.2: at A = 0
    # the tool axis does not depend on C, so the IKT cannot recover C from u):
    # the plan must take C from the program, not keep the previous C.
    j = pl.DataFrame(
        {
            "block": [0, 1, 2, 3, 4],
            "line": [1, 2, 3, 4, 5],
            "X": [0.0, 0.0, 5.0, 10.0, 15.0],
            "Y": [0.0] * 5,
            "Z": [-40.0, -60.0, -60.0, -60.0, -60.0],
            "A": [-20.0, -20.0, 0.0, 0.0, -20.0],
            "C": [0.0, 0.0, 0.0, 90.0, 90.0],
            "feed": [None, 1.5, 1.5, 1.5, 1.5],
            "motion": ["rapid", "feed", "feed", "feed", "feed"],
        }
    )
    tp = toolpath_from_joints(machine, j)
    sp = plan(machine, tp, feed=1.5, method="fir", interpolation=interpolation)
    c = sp["C"].to_numpy()
    clu = fkt(machine, sp.select(list("XYZAC")).to_numpy())
    # the sample nearest to block 3 (A = 0, C = 90 programmed)
    k = int(np.argmin(np.linalg.norm(clu[:, :3] - tp.select(list("xyz")).to_numpy()[3], axis=1)))
    assert c[k] == pytest.approx(90.0, abs=0.5)
    assert c.min() >= -1e-6 and c.max() <= 90.0 + 1e-6
    # and C turns during the move to block 3, not in a jump after it
    assert np.abs(np.diff(c)).max() < 5.0


def test_contour_error_and_search_across_a_retract(machine_c90: Machine) -> None:
    # A flip done as a retract: the C_L moves along the tool axis there, where
    # the contact point (1.9) has no normal. The contour error (1.18)-(1.21)
    # must still be defined over the cut, the retract samples count nothing,
    # and a search runs on the plan.
    from oga_rs import contour_error, search
    from oga_rs.simulation import simulate

    machine = machine_c90
    tp = read_toolpath(FIX / "flip_needed.cl")
    sp = plan(machine, tp, feed=2.0, flips="retract", method="fir")
    cutting = (sp["motion"] == "feed").to_numpy()
    assert (~cutting).sum() > 10
    # the reference against itself: zero contour error on every cutting sample
    ce0 = contour_error(machine, sp, sp)
    assert np.isfinite(ce0["eps_c"].to_numpy()).all()
    assert np.abs(ce0["eps_c"].to_numpy()[cutting]).max() < 1e-6  # mm: 1 nm
    assert ce0["cutting"].to_numpy().tolist() == cutting.tolist()
    res = simulate(machine, sp)
    ce = contour_error(machine, sp, res)
    e = np.abs(ce["eps_c"].to_numpy())
    assert np.isfinite(e[cutting]).all() and e[cutting].max() > 0.0
    r = search.fixed(machine, sp)
    assert np.isfinite(r.metrics["mean_abs_um"]) and r.metrics["mean_abs_um"] > 0.0
