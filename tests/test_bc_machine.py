"""The B/C trunnion: ``kinematics.kind = "table_bc"`` through the whole package.

The bundled ``generic_bc_trunnion`` (table tilting by B about machine Y,
rotary table C about its normal, LinuxCNC's xyzbc-trt) and its part
``thesis_like_xzb``: machine file, FKT/IKT ((1.1)-style C_L and tool axis
round trips), G-code B words, the planner (setpoints under Table 2.2's
limits by (2.30)), the drive model on ``[axes.B]`` and a search of the
contour error (3.4) end to end.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import data, search
from oga_rs.geometry import cl_from_cc_ball
from oga_rs.io import ToolpathError, read_gcode_joints, read_toolpath
from oga_rs.kinematics import fkt, ikt, toolpath_from_joints
from oga_rs.planning import utilisation

ROOT = Path(__file__).resolve().parents[1]
PARTS = ROOT / "fixtures" / "parts"
PART = "thesis_like_xzb"


@pytest.fixture(scope="module")
def bc():
    return oga_rs.Machine.bundled("generic_bc_trunnion")


@pytest.fixture(scope="module")
def mikron():
    return oga_rs.Machine.mikron_ucp710()


@pytest.fixture(scope="module")
def planned(bc):
    tp = read_toolpath(data.part_path(PART), travel=bc)
    sp, rep = oga_rs.plan(bc, tp, feed=3.0, return_report=True)
    return tp, sp, rep


# ------------------------------------------------------------------ machine file
def test_the_bundled_trunnion_is_a_bc_machine(bc, mikron):
    assert "generic_bc_trunnion" in data.machines()
    assert bc.kinematics_kind == "table_bc" and bc.tilt_axis == "B"
    assert bc.axes == ("X", "Y", "Z", "B", "C")
    assert mikron.kinematics_kind == "table_ac" and mikron.axes == oga_rs.AXES
    assert bc.data["kinematics"]["b_range"] == [-110.0, 110.0]
    assert "a_range" not in bc.data["kinematics"]
    # The B drive is the Mikron's A drive, carried over (marked in the file as an assumption).
    assert bc.axis("B") == mikron.axis("A")
    assert bc.limits_internal("B") == mikron.limits_internal("A")
    with pytest.raises(ValueError, match=r"unknown axis name 'A'.*X, Y, Z, B, C"):
        bc.axis("A")
    with pytest.raises(ValueError, match=r"unknown axis name 'B'.*X, Y, Z, A, C"):
        mikron.limits_internal("B")
    # Lossless round trip under the B names; with_values on a B path.
    again = oga_rs.Machine.from_toml_text(bc._core.to_toml_str())
    assert again == bc
    m2 = bc.with_values({"axes.B.velocity_pi.kp": 0.6})
    assert m2.axis("B")["velocity_pi"]["kp"] == 0.6
    # Every value line of the file carries a comment saying where it comes from.
    text = data.machine_path("generic_bc_trunnion").read_text(encoding="utf-8")
    bare = [ln for ln in text.splitlines() if "=" in ln and not ln.lstrip().startswith("#") and "#" not in ln]
    assert bare == []


def test_the_other_kinds_names_are_refused_naming_the_field(tmp_path):
    text = data.machine_path("generic_bc_trunnion").read_text(encoding="utf-8")
    p = tmp_path / "m.toml"
    p.write_text(text.replace("[axes.B", "[axes.A"), encoding="utf-8")
    with pytest.raises(ValueError, match=r"axes\.A.*table_bc.*\[axes\.B\]"):
        oga_rs.Machine.from_toml(p)
    p.write_text(text.replace('kind = "table_bc"', 'kind = "table_xy"'), encoding="utf-8")
    with pytest.raises(ValueError, match=r"kinematics\.kind.*table_xy"):
        oga_rs.Machine.from_toml(p)


# ------------------------------------------------------------------ kinematics
def test_ikt_fkt_round_trip_on_random_poses(bc):
    rng = np.random.default_rng(19)
    n = 2000
    b = rng.uniform(-110.0, 110.0, n)
    c = rng.uniform(-180.0, 180.0, n)
    br, cr = np.radians(b), np.radians(c)
    # u_w = (-sin B cos C, sin B sin C, cos B) (rust/src/kinematics/table_bc.rs)
    u = np.column_stack([-np.sin(br) * np.cos(cr), np.sin(br) * np.sin(cr), np.cos(br)])
    cl = rng.uniform(-200.0, 200.0, (n, 3))
    clu = np.column_stack([cl, u])
    q = np.vstack([ikt(bc, clu[k], previous=None) for k in range(n)])
    back = fkt(bc, q)
    np.testing.assert_allclose(back[:, :3], cl, atol=1e-9)
    np.testing.assert_allclose(back[:, 3:], u, atol=1e-12)
    assert np.all(np.abs(q[:, 3]) <= 110.0 + 1e-9)


def test_unreachable_tilt_names_the_sample_and_the_b_range(bc):
    t = math.radians(120.0)
    rows = [[0, 0, 0, 0, 0, 1], [0, 0, 0, -math.sin(t), 0, math.cos(t)]]
    with pytest.raises(ValueError, match=r"sample 1.*B range \[-110, 110\]"):
        ikt(bc, rows)


def test_toolpath_from_joints_takes_b_and_refuses_a(bc):
    joints = pl.DataFrame({"X": [0.0, 1.0], "Y": [0.0, 0.0], "Z": [-100.0, -100.0], "B": [0.0, 30.0], "C": [0.0, 90.0]})
    tp = toolpath_from_joints(bc, joints)
    assert {"B", "C"} <= set(tp.columns) and "A" not in tp.columns
    # B = 30°, C = 90°: u = (0, sin 30°, cos 30°)
    np.testing.assert_allclose(tp.select("i", "j", "k").row(1), (0.0, 0.5, math.sqrt(3) / 2), atol=1e-15)
    with pytest.raises(ValueError, match=r"have the column A, but the table_bc"):
        toolpath_from_joints(bc, joints.rename({"B": "A"}))


# ------------------------------------------------------------------ G-code
B_JOINT = """%
(B/C joint-form program for a trunnion, written for this test)
G90 G21 G94
G0 X0 Y0 Z10 B0 C0
G1 Z0 F1000
G1 X10 B10 C0
G1 X20 B10 C90
M30
%
"""

A_JOINT = """G90 G21 G94
G0 X0 Y0 Z10 A0 C0
G1 Z0 F1000
G1 Y10 A10
M30
"""

VECTOR = """G90 G21 G94
TRAORI
G0 X0 Y0 Z10 A3=0 B3=0 C3=1
G1 Z0 F1000
G1 X10 A3=-0.17364817767 B3=0 C3=0.98480775301
G1 X20 A3=-0.34202014333 B3=0 C3=0.93969262079
TRAFOOF
M30
"""


def test_b_words_read_on_a_bc_machine(bc, tmp_path):
    p = tmp_path / "bc.nc"
    p.write_text(B_JOINT, encoding="utf-8")
    j = read_gcode_joints(p, machine=bc)
    assert j.columns[:7] == ["block", "line", "X", "Y", "Z", "B", "C"]
    assert j["B"].to_list()[-2:] == [10.0, 10.0] and j["C"].to_list()[-1] == 90.0
    tp = read_toolpath(p, travel=bc)  # through the B/C machine's FKT (no warning: exact)
    np.testing.assert_allclose(
        tp.select("x", "y", "z", "i", "j", "k").to_numpy(),
        fkt(bc, j.select("X", "Y", "Z", "B", "C").to_numpy()),
        atol=1e-12,
    )
    s10 = math.sin(math.radians(10.0))
    c10 = math.cos(math.radians(10.0))
    # hand-computed u = (-sin B cos C, sin B sin C, cos B): B = 10, C = 0 and C = 90
    np.testing.assert_allclose(tp.select("i", "j", "k").row(2), (-s10, 0.0, c10), atol=1e-15)
    np.testing.assert_allclose(tp.select("i", "j", "k").row(3), (0.0, s10, c10), atol=1e-15)


def test_the_other_kinds_rotary_word_is_refused_naming_the_line(bc, mikron, tmp_path):
    p = tmp_path / "bc.nc"
    p.write_text(B_JOINT, encoding="utf-8")
    with pytest.raises(ToolpathError, match=r"bc\.nc:4: B axis word.*rotary axes A and C.*table_bc"):
        read_toolpath(p, travel=mikron)
    with pytest.raises(ToolpathError, match=r"bc\.nc:4: B axis word"):
        read_gcode_joints(p)  # default: the A/C machine
    q = tmp_path / "ac.nc"
    q.write_text(A_JOINT, encoding="utf-8")
    with pytest.raises(ToolpathError, match=r"ac\.nc:2: A axis word.*rotary axes B and C.*table_ac"):
        read_toolpath(q, travel=bc)
    with pytest.raises(ToolpathError, match=r"ac\.nc:2: A axis word"):
        read_gcode_joints(q, tilt_axis="B")


def test_tool_vectors_plan_on_both_kinds_through_the_ikt(bc, mikron, tmp_path):
    p = tmp_path / "vec.mpf"
    p.write_text(VECTOR, encoding="utf-8")
    for m, tilt in ((bc, "B"), (mikron, "A")):
        tp = read_toolpath(p, travel=m)
        sp = oga_rs.plan(m, tp, feed=1.0)
        assert tilt in sp.columns and ({"A", "B"} - {tilt}).isdisjoint(sp.columns)
        back = fkt(m, sp.select(m.axes).to_numpy())
        # the last sample is the last block: C_L and u of the program
        np.testing.assert_allclose(back[-1, :3], [20.0, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(back[-1, 3:], tp.select("i", "j", "k").row(-1), atol=1e-9)
    # the tool leans towards -x in the X-Z plane: B moves, C stays (B/C); A/C needs C = ±90°.
    sp = oga_rs.plan(bc, read_toolpath(p, travel=bc), feed=1.0)
    assert sp["C"].n_unique() == 1 and abs(sp["B"][-1]) == pytest.approx(20.0, abs=1e-9)
    spa = oga_rs.plan(mikron, read_toolpath(p, travel=mikron), feed=1.0)
    assert abs(abs(spa["C"][-1]) - 90.0) < 1e-9 and abs(spa["A"][-1]) == pytest.approx(20.0, abs=1e-9)


def test_the_planner_refuses_a_joint_column_of_the_other_kind(bc):
    tp = pl.DataFrame(
        {"x": [0.0, 1.0], "y": [0.0, 0.0], "z": [0.0, 0.0], "i": [0.0, 0.0], "j": [0.0, 0.0], "k": [1.0, 1.0]}
    ).with_columns(pl.lit(0.0).alias("A"), pl.lit(0.0).alias("C"))
    with pytest.raises(ValueError, match=r"row 0.*joint column A.*table_bc.*B, C"):
        oga_rs.plan(bc, tp)


# ------------------------------------------------------------------ the bundled B/C part
@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("generate_bc_parts", PARTS / "generate_bc_parts.py")
    mod = importlib.util.module_from_spec(spec)  # pyright: ignore[reportArgumentType]
    sys.modules["generate_bc_parts"] = mod
    spec.loader.exec_module(mod)  # pyright: ignore[reportOptionalMemberAccess]
    return mod


def test_the_bc_part_is_regenerated_byte_for_byte(gen, tmp_path):
    paths = gen.generate(tmp_path)
    assert sorted(p.name for p in paths) == [f"{PART}.cl", f"{PART}_cc.csv"]
    for p in paths:
        assert p.read_bytes() == (PARTS / p.name).read_bytes(), p.name
    cl = read_toolpath(PARTS / f"{PART}.cl")
    cc = pl.read_csv(PARTS / f"{PART}_cc.csv")
    assert cl.height == cc.height
    u = cl.select("i", "j", "k").to_numpy()
    n = cc.select("n_x", "n_y", "n_z").to_numpy()
    # ball tool (1.1): C_L = C_C + r (n - u); the profile and the axes stay in the X-Z plane
    np.testing.assert_allclose(
        cl.select("x", "y", "z").to_numpy(),
        cl_from_cc_ball(cc.select("cc_x", "cc_y", "cc_z").to_numpy(), n, u, 5.0),
        atol=2e-8,
    )
    assert np.all(cl["y"].to_numpy() == 0.0) and np.all(cl["j"].to_numpy() == 0.0)


def test_the_bc_part_plans_with_x_z_b_moving(bc, planned):
    tp, sp, rep = planned
    assert sp.columns == ["t", "s", "X", "Y", "Z", "B", "C", "feed", "motion"]
    assert search.moving_axes(sp) == ("X", "Z", "B")
    assert sp["C"].n_unique() == 1
    b = sp["B"].to_numpy()
    # tilt 5° at the flat start, the tool axis turning with the profile's heading
    assert abs(b[0]) == pytest.approx(5.0, abs=1e-9) and 60.0 < np.abs(b).max() < 70.0
    # (2.30) differences of the setpoints within Table 2.2's limits (the machine file's)
    util = utilisation(bc, sp)
    assert util["axis"].to_list() == list(bc.axes)
    assert float(util.select(pl.max_horizontal("v_ratio", "a_ratio", "j_ratio")).max().item()) <= 1.0 + 1e-9
    assert rep.cutting_deviation["cl_mm"] < 0.01 and rep.cutting_deviation["axis_deg"] < 0.5
    # The FKT of the planned samples stays on the programmed C_L polyline.
    back = fkt(bc, sp.select(bc.axes).to_numpy())
    assert np.abs(back[:, 1]).max() < 1e-9  # y = 0
    np.testing.assert_allclose(back[-1, :3], tp.select("x", "y", "z").row(-1), atol=1e-9)


def test_the_b_drive_is_the_mikrons_a_drive_bit_for_bit(bc, mikron, planned):
    _, sp, _ = planned
    ac = sp.rename({"B": "A"})
    rb = oga_rs.simulate(bc, sp, axes=["X", "Z", "B"])
    ra = oga_rs.simulate(mikron, ac, axes=["X", "Z", "A"])
    for col in ("", "_err", "_vel", "_i_max"):
        np.testing.assert_array_equal(rb[f"B{col}"].to_numpy(), ra[f"A{col}"].to_numpy())


def test_the_bc_part_is_searched_end_to_end(bc, planned):
    """r0 at the machine's nominal gains, then OGA(a) on K^F (§2.3.6.1): the
    search lowers the mean contour error (3.4) of the B/C part."""
    _, sp, _ = planned
    r0 = search.fixed(bc, sp)
    assert r0.schedule.columns[:1] == ["t"] and "kp_B" in r0.schedule.columns and "kp_A" not in r0.schedule.columns
    a2 = search.oga_a(bc, sp, "kf")
    assert set(a2.utilisation["axis"].to_list()) == {"X", "Z", "B"}
    assert a2.mean_abs_um < 0.5 * r0.mean_abs_um, (a2.mean_abs_um, r0.mean_abs_um)
    # the K^F schedule of B stays inside its admissible range (the machine file's Table 3.1-kind range)
    lo, hi = bc.kf_range("B")
    kf = a2.schedule["kf_B"].to_numpy()
    assert kf.min() >= lo - 1e-12 and kf.max() <= hi + 1e-12


def test_the_cli_resolves_the_bundled_trunnion_and_its_part(tmp_path, capsys):
    """`oga plan --machine generic_bc_trunnion thesis_like_xzb` (the names `oga demo` resolves the same
    way, through oga_rs.data and pipeline.load_machine)."""
    import json

    from oga_rs.cli import main
    from oga_rs.pipeline import load_machine

    assert load_machine("generic_bc_trunnion") == oga_rs.Machine.bundled("generic_bc_trunnion")
    out = tmp_path / "sp.parquet"
    assert main(["--json", "plan", PART, "--machine", "generic_bc_trunnion", "-o", str(out)]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    sp = pl.read_parquet(out)
    assert info["samples"] == sp.height and "B" in sp.columns and "A" not in sp.columns
