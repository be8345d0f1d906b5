"""What CAM systems write: NX CLSF, Creo, CATIA, CAMWorks, GPOST APT and
LinuxCNC / Fanuc / Sinumerik G-code (thesis Ch.1 §2.4: the G1 tool path of
(C_L, u) blocks the planner interpolates). The fixtures in
fixtures/toolpaths/dialects/ were written by hand from each dialect's
documentation (see its README); every accepted file is checked for the exact
geometry it must produce, every refusal for its line and its words."""

from __future__ import annotations

import math
import random
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from benchmarks import rs274_oracle

from oga_rs import Machine, read_toolpath
from oga_rs.io import CHORD_TOLERANCE, ToolpathError, ToolpathWarning, read_gcode_joints, read_toolpath_with_warnings

ROOT = Path(__file__).resolve().parents[1]
DIA = ROOT / "fixtures" / "toolpaths" / "dialects"
MIKRON_TRAVEL = ((-355.0, 355.0), (-275.0, 275.0), (-500.0, 0.0))


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _rows(df: pl.DataFrame, line: int) -> pl.DataFrame:
    return df.filter(pl.col("line") == line)


def _arc_with_start(df: pl.DataFrame, line: int) -> np.ndarray:
    """The rows of the arc ending at ``line``, preceded by its start point."""
    idx = np.flatnonzero(df["line"].to_numpy() == line)
    assert idx.size and idx[0] > 0
    xyz = df.select("x", "y", "z").to_numpy()
    return xyz[idx[0] - 1 : idx[-1] + 1]


def _check_arc(pts: np.ndarray, centre, normal, radius, tol=CHORD_TOLERANCE):
    """Samples on the circle (radial distance = radius), every chord within
    ``tol`` of the arc, and the swept angle (signed about ``normal``, rad)."""
    c, n = np.asarray(centre, float), np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    d = pts - c
    radial = d - np.outer(d @ n, n)
    r = np.linalg.norm(radial, axis=1)
    np.testing.assert_allclose(r, radius, atol=1e-9, rtol=0)
    mid = 0.5 * (radial[1:] + radial[:-1])
    sag = radius - np.linalg.norm(mid, axis=1)  # chord midpoint to circle
    assert sag.max() <= tol * (1 + 1e-9) and sag.max() > tol / 4  # within tolerance, not needlessly fine
    e1 = radial[0] / r[0]
    e2 = np.cross(n, e1)
    ang = np.unwrap(np.arctan2(radial @ e2, radial @ e1))
    return float(ang[-1] - ang[0]), d @ n


# ------------------------------------------------------------------ APT dialects
def test_nx_clsf_operations_arcs_helix_axis_and_frames():
    """NX CLSF (NX doc, CLSF Manager: CIRCLE/x,y,z,i,j,k,r,t,f,d,e[,TIMES,n])."""
    df, notes = read_toolpath_with_warnings(DIA / "nx_clsf.cls")
    assert df.columns[-2:] == ["motion", "operation"]
    assert df["operation"].unique(maintain_order=True).to_list() == ["FACE_MILL", "VARIABLE_CONTOUR"]
    # RAPID makes only the next GOTO a rapid
    assert _rows(df, 11)["motion"].to_list() == ["rapid"] and _rows(df, 14)["motion"].to_list() == ["feed"]
    assert _rows(df, 14)["feed"].to_list() == [0.25]
    # CIRCLE about +Z from (-12.5, 0, 0) to (0, 12.5, 0): counterclockwise, 270 deg through y < 0
    sweep, axial = _check_arc(_arc_with_start(df, 17), (0, 0, 0), (0, 0, 1), 12.5)
    assert sweep == pytest.approx(1.5 * math.pi, abs=1e-9)
    np.testing.assert_allclose(axial, 0.0, atol=1e-12)
    assert _rows(df, 17)["y"].min() == pytest.approx(-12.5, abs=1e-3)
    # end point at the start point: a full circle, not a dropped duplicate
    sweep, _ = _check_arc(_arc_with_start(df, 19), (0, 0, 0), (0, 0, 1), 12.5)
    assert sweep == pytest.approx(2 * math.pi, abs=1e-9)
    # helix with TIMES,2: the end point on the second turn, z linear in the angle from 0 to -2
    pts = _arc_with_start(df, 21)
    sweep, axial = _check_arc(pts, (0, 0, -1), (0, 0, 1), 12.5)
    assert sweep == pytest.approx(1.5 * math.pi + 2 * math.pi, abs=1e-9)
    d = pts[:, :2]
    ang = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    np.testing.assert_allclose(pts[:, 2], -2.0 * (ang - ang[0]) / (ang[-1] - ang[0]), atol=1e-9)
    # a 3-value GOTO after a 6-value one keeps the last programmed tool axis
    u22 = _rows(df, 22).select("i", "j", "k").to_numpy()[0]
    np.testing.assert_allclose(u22, [0, 0.2588190, 0.9659258], atol=1e-7)
    np.testing.assert_allclose(_rows(df, 23).select("i", "j", "k").to_numpy()[0], u22)
    np.testing.assert_allclose(_rows(df, 26).select("i", "j", "k").to_numpy()[0], u22)
    # the second MSYS (origin 100, 0, 0, X along y, Y along -x) is converted into the first (Z down)
    np.testing.assert_allclose(_rows(df, 35).select("x", "y", "z").to_numpy()[0], [100.0, -5.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(_rows(df, 32).select("x", "y", "z").to_numpy()[0], [100.0, 0.0, -10.0], atol=1e-12)
    np.testing.assert_allclose(_rows(df, 35).select("i", "j", "k").to_numpy()[0], [0, 0, -1], atol=1e-12)
    # PAINT, LOAD/TOOL, SELECT, TLDATA are silent; the frame change is noted
    assert len(notes) == 1 and "frame changed at line 29" in notes[0]


def test_creo_continued_comment_circle_on_continuation_and_point_list_and_drill_cycle():
    """Creo (PTC help: CL Output for Circular Interpolation: CIRCLE/x,y,z,i,j,k,r, right-hand rule)."""
    df, notes = read_toolpath_with_warnings(DIA / "creo.ncl")
    assert notes == []  # the continued '$$-> CSYS ... $' comment is a comment
    # three arcs of the point list after CIRCLE, centre (0, 0, -1), r = 20, counterclockwise
    for line, want in ((22, 45), (23, 45), (24, 90)):
        sweep, axial = _check_arc(_arc_with_start(df, line), (0, 0, -1), (0, 0, 1), 20.0)
        assert sweep == pytest.approx(math.radians(want), abs=1e-9)
        np.testing.assert_allclose(axial, 0.0, atol=1e-12)
    assert _rows(df, 25).height == 1  # the GOTO after the list is straight again
    # CYCLE/DRILL, depth 6.16, MMPM 200, clearance 2: approach, feed to depth, retract per hole
    for line, (x, y) in ((31, (10, 10)), (32, (30, 10))):
        r = _rows(df, line)
        np.testing.assert_allclose(r.select("x", "y").to_numpy(), [[x, y]] * 3)
        assert r["z"].to_list() == [2.0, -6.16, 2.0]
        assert r["motion"].to_list() == ["rapid", "feed", "rapid"]
        assert r["feed"].to_list() == [None, 0.2, None]


def test_camworks_unit_six_value_circle_and_drill_and_peck_cycles():
    df, notes = read_toolpath_with_warnings(DIA / "camworks.apt")
    assert notes == []
    # CIRCLE with 6 values (no radius): radius from the start point; axis -Z: clockwise from above
    pts = _arc_with_start(df, 15)
    sweep, _ = _check_arc(pts, (20, 10, -2), (0, 0, -1), 5.0)
    assert sweep == pytest.approx(math.pi / 2, abs=1e-9)
    assert (pts[:, 0] >= 20 - 1e-9).all() and (pts[:, 1] <= 10 + 1e-9).all()  # the lower right quarter
    r = _rows(df, 20)  # CYCLE/DRILL,DEPTH,12,MMPM,150,CLEAR,3 at (40, 40, 0)
    assert r["z"].to_list() == [3.0, -12.0, 3.0] and r["feed"].to_list() == [None, 0.15, None]
    r = _rows(df, 22)  # CYCLE/DEEP,DEPTH,10,STEP,4,...,CLEAR,2 at (60, 40, 0): pecks with full retracts
    assert r["z"].to_list() == [2.0, -4.0, 2.0, -4.0, -8.0, 2.0, -8.0, -10.0, 2.0]
    assert r["motion"].to_list() == ["rapid", "feed", "rapid", "rapid", "feed", "rapid", "rapid", "feed", "rapid"]
    assert (_rows(df, 25)["z"] == 25.0).all()  # CYCLE/OFF: the next GOTO is a move again


def test_catia_bare_multax_tlaxis_and_12_value_csys():
    df, notes = read_toolpath_with_warnings(DIA / "catia.aptsource")
    u = df.select("i", "j", "k").to_numpy()
    np.testing.assert_allclose(u[0], [0, 0, 1])  # TLAXIS before the first GOTO
    np.testing.assert_allclose(u[2], u[1])  # 3-value GOTO keeps the axis
    np.testing.assert_allclose(u[4], u[3])
    # CSYS rotates +90 deg about Z and shifts by 50 in x: (10, 0, 0) -> (50, 10, 0)
    np.testing.assert_allclose(_rows(df, 27).select("x", "y", "z").to_numpy()[0], [50.0, 10.0, 0.0], atol=1e-9)
    assert df["feed"].to_list() == [None] + [1.5] * 5
    assert len(notes) == 1 and "frame changed" in notes[0]


def test_gpost_remark_without_slash_ppword_camera_inches_and_ipr():
    df, notes = read_toolpath_with_warnings(DIA / "gpost.cl")
    assert notes == []
    np.testing.assert_allclose(
        df.select("x", "y", "z").to_numpy(), [[0, 0, 25.4], [0, 0, 0], [50.8, 0, 0], [50.8, 25.4, 0]]
    )
    # IPM 20 -> 0.508 m/min; 0.002 in/rev at 2000 rpm -> 101.6 mm/min
    np.testing.assert_allclose(df["feed"].to_numpy()[1:], [0.508, 0.508, 0.1016], rtol=1e-12)


def test_fedrat_per_revolution_uses_the_spindle_speed(tmp_path):
    p = _write(tmp_path, "r.cl", "SPINDL/RPM,1500,CLW\nFEDRAT/MMPR,0.1\nGOTO/0,0,0\nGOTO/1,0,0\n")
    assert read_toolpath(p)["feed"].to_list() == [pytest.approx(0.15)] * 2
    p = _write(tmp_path, "r2.cl", "FEDRAT/0.2,MMPR\nGOTO/0,0,0\n")
    with pytest.raises(ToolpathError, match="needs the spindle speed") as e:
        read_toolpath(p)
    assert e.value.line == 1


def test_unknown_words_are_collected_not_printed(tmp_path):
    p = _write(tmp_path, "w.cl", "FOOBAR/1,2\nGOTO/0,0,0\nBAZ/3\nGOTO/1,0,0\n")
    df, notes = read_toolpath_with_warnings(p)
    assert df.height == 2
    assert len(notes) == 1 and "FOOBAR (line 1), BAZ (line 3)" in notes[0]


@pytest.mark.parametrize(
    "text, line, words",
    [
        ("GOTO/0,0,0\nNURBS/\nKNOT/0,0,0,1,1,1\nCNTRL/0,0,0\n", 2, "NX spline output"),
        ("GOTO/0,0,0\nMOVNRB/ON,4,8,0,4,10\n", 2, "MOVNRB"),
        ("GOTO/0,0,0\nGOHOME\n", 2, "home position"),
        ("GOTO/0,0,0\nGOFWD/(CIRCLE/0,0,0,5),ON,(LINE/0,0,0,1,1,0)\n", 2, "part-programming geometry"),
        ("GOTO/0,0,0\nCYCLE/CSINK,10,90,MMPM,100\nGOTO/5,5,0\n", 2, "unsupported cycle"),
        ("GOTO/0,0,0\nCYCLE/DRILL,1,2,3,MMPM,100\n", 2, "unnamed values"),
        ("GOTO/0,0,0\nCYCLE/DEEP,DEPTH,5,MMPM,100\n", 2, "STEP"),
        ("GOTO/10,0,0\nCIRCLE/0,0,0,0,0,1,10\nGOTO/0,11,0\n", 3, "not on the circle"),
        ("GOTO/10,0,0\nCIRCLE/0,0,0,0,0,1,12\nGOTO/0,10,0\n", 3, "programmed radius 12"),
        ("GOTO/10,0,0\nCIRCLE/0,0,0,0,0,1,10,1\nGOTO/0,10,0\n", 2, "got 8"),
        ("GOTO/10,0,0\nCIRCLE/0,0,0,0,0,1,10\nFINI\n", 2, "without a following GOTO"),
        ("CIRCLE/0,0,0,0,0,1,10\nGOTO/0,10,0\n", 1, "no start point"),
        ("GOTO/10,0,0\nCIRCLE/0,0,0,0,0,1,10\nRAPID\nGOTO/0,10,0\n", 4, "RAPID after CIRCLE"),
        ("MSYS/0,0,0,1,0,0,0,0.9,0\nGOTO/0,0,0\n", 1, "not orthonormal"),
        ("GOTO/0,0,0\n1.0,2.0,3.0\nFEDRAT/100\n4,5,6\n", 4, "outside a GOTO"),
        ("UNIT/FEET\nGOTO/0,0,0\n", 1, "unknown units"),
        ("GOTO/0,0,0\nORIGIN/5,0,0\n", 2, "ORIGIN"),
        ("GOTO/0,0,0\nRAPTO/5\n", 2, "RAPTO with values"),
    ],
)
def test_apt_refusals_name_line_and_construct(tmp_path, text, line, words):
    p = _write(tmp_path, "p.cl", text)
    with pytest.raises(ToolpathError, match=words) as e:
        read_toolpath(p)
    assert e.value.line == line


def test_creo_point_list_lines_are_moves(tmp_path):
    p = _write(tmp_path, "l.ncl", "FEDRAT / 100, MMPM\nGOTO / 0, 0, 0\n  1, 0, 0\n  2, 0, 0\n")
    df = read_toolpath(p)
    assert df["x"].to_list() == [0.0, 1.0, 2.0] and df["line"].to_list() == [2, 3, 4]


def test_inch_declaration_on_mm_coordinates_is_refused_with_the_numbers(tmp_path):
    p = _write(tmp_path, "big.cl", "UNITS/INCHES\nGOTO/0,0,0\nGOTO/212.6,0,0\nGOTO/212.6,150,-40\n")
    with pytest.raises(
        ToolpathError, match=r"span 5400\.0 x 3810\.0 x 1016\.0 mm.*declares inches.*212\.6 x 150\.0 x 40\.0 mm"
    ):
        read_toolpath(p, travel=MIKRON_TRAVEL)
    with pytest.warns(ToolpathWarning, match="implausible extent for inches"):
        assert read_toolpath(p).height == 3
    # the same numbers in mm fit the travel
    q = _write(tmp_path, "ok.cl", "UNITS/MM\nGOTO/0,0,0\nGOTO/212.6,0,0\nGOTO/212.6,150,-40\n")
    assert read_toolpath(q, travel=MIKRON_TRAVEL).height == 3


def test_content_sniffing_and_new_extensions(tmp_path):
    src = (DIA / "gpost.cl").read_text()
    for name in ("part.txt", "part.clsf", "part.ncl", "part.cls"):
        assert read_toolpath(_write(tmp_path, name, src)).height == 4
    g = (DIA / "g95.nc").read_text()
    assert read_toolpath(_write(tmp_path, "prog.txt", g)).height == 4
    with pytest.raises(ValueError, match="content"):
        read_toolpath(_write(tmp_path, "notes.txt", "hello\n"))


# ------------------------------------------------------------------ G-code
def test_gcode_arcs_in_three_planes_with_ijk_r_turns_and_helix():
    """LinuxCNC G-code reference: G2/G3 centre format (I/J/K incremental, G90.1
    absolute), radius format (R < 0: more than 180 deg), P turns, G17/G18/G19."""
    df = read_toolpath(DIA / "linuxcnc_arcs.ngc")
    sweep, _ = _check_arc(_arc_with_start(df, 7), (0, 0, 0), (0, 0, 1), 10)  # G3 I-10: quarter CCW
    assert sweep == pytest.approx(math.pi / 2, abs=1e-9)
    sweep, _ = _check_arc(_arc_with_start(df, 8), (-10, 10, 0), (0, 0, -1), 10)  # G2 R10: short, centre (-10, 10)
    assert sweep == pytest.approx(math.pi / 2, abs=1e-9)
    sweep, _ = _check_arc(_arc_with_start(df, 9), (0, 0, 0), (0, 0, 1), 10)  # P2: two full turns
    assert sweep == pytest.approx(4 * math.pi, abs=1e-9)
    pts = _arc_with_start(df, 10)  # G18 G3: counterclockwise about +Y, from -X over +Z to +X
    sweep, _ = _check_arc(pts, (0, 0, 0), (0, 1, 0), 10)
    assert sweep == pytest.approx(math.pi, abs=1e-9) and pts[:, 2].max() == pytest.approx(10, abs=1e-3)
    pts = _arc_with_start(df, 11)  # G19 G3 about +X from y = 0 to y = 10 through z < 0
    sweep, _ = _check_arc(pts, (10, 5, 0), (1, 0, 0), 5)
    assert sweep == pytest.approx(math.pi, abs=1e-9) and pts[:, 2].min() == pytest.approx(-5, abs=1e-3)
    pts = _arc_with_start(df, 12)  # helix: one full turn while z goes 0 -> -3
    sweep, axial = _check_arc(pts, (5, 10, 0), (0, 0, 1), 5)
    assert sweep == pytest.approx(2 * math.pi, abs=1e-9)
    np.testing.assert_allclose(axial, -3 * np.linspace(0, 1, len(pts)), atol=1e-9)
    sweep, _ = _check_arc(_arc_with_start(df, 13), (5, 10, -3), (0, 0, 1), 5)  # G90.1: absolute centre
    assert sweep == pytest.approx(math.pi, abs=1e-9)
    sweep, _ = _check_arc(_arc_with_start(df, 15), (0, 5, -3), (0, 0, -1), 5)  # the long way, 270 deg
    assert sweep == pytest.approx(1.5 * math.pi, abs=1e-9)
    assert _rows(df, 16)["feed"].to_list() == [0.6] * _rows(df, 16).height  # F on an arc block
    assert set(df["motion"].to_list()) == {"rapid", "feed"} and df["motion"][0] == "rapid"


def test_gcode_full_circles_from_centre_words_alone():
    """RS274/NGC centre format: a G2/G3 block with I/J/K but no end point words
    ends where it starts, a full circle (also a bare ``I J`` block while G2 is
    modal); these blocks were skipped as "no axis words" before, dropping the
    cut. Inch program: every length x 25.4."""
    df = read_toolpath(DIA / "linuxcnc_full_circles.ngc", reversal_angle=None)  # the circles start at sharp turns
    mm = 25.4
    cases = [  # line, centre (in), axis, radius (in), sweep
        (5, (1.5, 1.5, 0), (0, 0, -1), math.sqrt(0.5), 2 * math.pi),  # G2 I.5 J.5
        (6, (0.75, 1, 0), (0, 0, -1), 0.25, 2 * math.pi),  # modal G2, I-.25 J0
        (8, (1.5, 1, 0.6), (0, 1, 0), math.sqrt(0.5), 2 * math.pi),  # G18 G3
        (9, (1, 1, -0.1), (-1, 0, 0), 0.2, 2 * math.pi),  # G19 G2
        (10, (1.5, 1, 0.1), (0, 0, 1), 0.5, 4 * math.pi),  # end words = start, P2
    ]
    for line, centre, axis, radius, turn in cases:
        pts = _arc_with_start(df, line)
        sweep, _ = _check_arc(pts, np.multiply(centre, mm), axis, radius * mm)
        assert sweep == pytest.approx(turn, abs=1e-9), line
        np.testing.assert_allclose(pts[-1], pts[0], atol=1e-9)


def test_gcode_radius_arc_without_end_words_is_refused_naming_the_line(tmp_path):
    """The radius format cannot describe a full circle (rs274: "X and Y words
    missing for arc in xy plane"): refused, not skipped."""
    p = tmp_path / "r_only.ngc"
    p.write_text("G21 G17\nG0 X0 Y0 Z0\nG1 X1 F100\nG2 R5\nG0 Z5\nM2\n")
    with pytest.raises(ToolpathError, match=r"r_only.ngc:4: radius-format arc \(R\) without end point words X/Y"):
        read_toolpath(p)


def test_gcode_inverse_time_feed():
    """G93: F is the inverse of the block time in minutes; the row feed is length x F
    (the programmed X, Y, Z length: A/C move, so the rows are read through the machine)."""
    df, notes = read_toolpath_with_warnings(DIA / "linuxcnc_g93.ngc", travel=Machine.mikron_ucp710())
    f = {ln: g["feed"].to_list() for ln, g in df.group_by("line", maintain_order=True)}
    assert f[(5,)] == [pytest.approx(math.hypot(10, 10) * 6 / 1000)]
    assert f[(6,)] == [pytest.approx(10 * 12 / 1000)]
    assert f[(7,)] == [None]  # rotary only: no linear feed, named in a warning
    assert all(v == pytest.approx(5 * math.pi * 3 / 1000) for v in f[(8,)])
    assert f[(10,)] == [0.5]  # G94 again
    assert any("inverse-time (G93) block(s) move only rotary axes (lines 7)" in n for n in notes)
    # the joint reader parses the same blocks, so it warns about the same line
    with pytest.warns(ToolpathWarning, match=r"move only rotary axes \(lines 7\)"):
        j = read_gcode_joints(DIA / "linuxcnc_g93.ngc")
    assert j.filter(pl.col("line") == 7)[["A", "C"]].row(0) == (20.0, 90.0)
    # A/C move linearly along the arc of line 8 (unchanged there)
    assert (j.filter(pl.col("line") == 8)["C"] == 90.0).all()


def test_gcode_partial_first_block_harmless_words_percent_frame_and_bom():
    df, notes = read_toolpath_with_warnings(DIA / "haas_partial.nc")
    np.testing.assert_allclose(
        df.select("x", "y", "z").to_numpy(),
        [[10, 20, 5], [10, 20, -1], [30, 20, -1], [30, 40, -1], [35, 40, -1], [35, 40, 5]],
    )
    assert df["motion"].to_list() == ["rapid", "feed", "feed", "feed", "feed", "rapid"]
    assert df["line"].to_list() == [7, 10, 11, 12, 14, 15]
    assert any("X taken from line 9, Y taken from line 9" in n for n in notes)
    assert any("skipped 2 line(s) outside the % frame" in n for n in notes)
    # a given start position instead
    d2, notes2 = read_toolpath_with_warnings(DIA / "haas_partial.nc", start=(0.0, 0.0, 50.0))
    np.testing.assert_allclose(d2.select("x", "y", "z").to_numpy()[:2], [[0, 0, 5], [10, 20, 5]])
    assert not any("taken from line" in n for n in notes2)


def test_gcode_per_revolution_feed():
    df = read_toolpath(DIA / "g95.nc")
    assert df["feed"].to_list() == [None, pytest.approx(0.12), pytest.approx(0.12), 0.6]  # 0.1 mm/rev x 1200 rpm


@pytest.mark.parametrize(
    "text, line, words",
    [
        ("0 BEGIN PGM 12 MM\n1 BLK FORM 0.1 Z X+0 Y+0 Z-20\n2 L X+10 Y+0 R0 FMAX\n", 1, "Heidenhain conversational"),
        ("DEF REAL _DEPTH\n_DEPTH = 5\nG1 X0 Y0 Z0 F100\n", 1, "Sinumerik variables"),
        ("G1 X0 Y0 Z0 F100\nR1=5\n", 2, "Sinumerik variables"),
        ("G1 X0 Y0 Z0 F100\nG1 X=_POS Y0\n", 2, "Sinumerik variables"),
        ("G1 X0 Y0 Z0 F100\nAROT Y90.\nG1 X10\n", 2, "frame AROT"),
        ("G1 X0 Y0 Z0 F100\nTRANS X0 Y0 Z0\n", 2, "frame TRANS"),
        ("G1 X0 Y0 Z0 F100\nATRANS X10\n", 2, "frame ATRANS"),
        ("G1 X0 Y0 Z0 F100\nROT Z45\n", 2, "frame ROT"),
        ("G1 X0 Y0 Z0 F100\nSCALE X2\n", 2, "frame SCALE"),
        ("G1 X0 Y0 Z0 F100\nMIRROR X0\n", 2, "frame MIRROR"),
        ('G1 X0 Y0 Z0 F100\nCYCLE800(1,"TC1",0,57,0,0,0,0,0,0,0,0,0,1)\n', 2, "CYCLE800"),
        ("TRAORI\nG1 X0 Y0 Z0 A2=10 B2=0 C2=0 F100\n", 2, "orientation by angles"),
        ("TRAORI\nORIEULER\nG1 X0 Y0 Z0 F100\n", 2, "ORIEULER"),
        ("G1 X0 Y0 Z0 F100\nCYCLE81(10,0,2,-5)\n", 2, "Sinumerik cycle CYCLE81"),
        ("G1 X0 Y0 Z0 F100\nG81 X5 Y5 Z-3 R1\n", 2, "canned cycle G81"),
        ("G1 X0 Y0 Z0 F100\nG41 D1 X5\n", 2, "cutter radius compensation"),
        ("G1 X0 Y0 Z0 F100\n#1 = 5\n", 2, "parameters or expressions"),
        ("G1 X0 Y0 Z[1+1] F100\n", 1, "parameters or expressions"),
        ("o100 sub\nG1 X0 Y0 Z0 F100\no100 endsub\n", 1, "o-code"),
        ("G1 X0 Y0 Z0 B10 F100\n", 1, "B axis word"),
        ("G1 X0 Y0 Z0 U1 F100\n", 1, "unsupported address U"),
        ("G1 X0 Y0 Z0 F100\nPOLY\n", 2, "unknown control keyword POLY"),
        ("G1 X0 Y0 Z0 F100\nG93\nG1 X1\n", 3, "no F word"),
        ("G21 G95\nG1 X0 Y0 Z0 F0.1\n", 2, "needs the spindle speed"),
        ("G1 X10 Y0 Z0 F100\nG3 X0 Y11 I-10 J0\n", 2, "not on the circle"),
        ("G1 X10 Y0 Z0 F100\nG3 X0 Y10 R2\n", 2, "smaller than half the chord"),
        ("G1 X10 Y0 Z0 F100\nG3 X10 Y0 R5\n", 2, "full circle needs I/J/K"),
        ("G1 X10 Y0 Z0 F100\nG3 X0 Y10 I-10 J0 K1\n", 2, "along the plane normal"),
        ("G1 X10 Y0 Z0 F100\nG1 X0 I5\n", 2, "outside G2/G3"),
        ("G3 X0 Y10 I-10 J0 F100\n", 1, "unknown position"),
        ('T="MILL_10" "\nG1 X0 Y0 Z0 F100\n', 1, "quoted text"),
    ],
)
def test_gcode_refusals_name_the_dialect_and_line(tmp_path, text, line, words):
    p = _write(tmp_path, "p.mpf", text)
    with pytest.raises(ToolpathError, match=words) as e:
        read_toolpath(p)
    assert e.value.line == line


def test_heidenhain_by_extension_and_content(tmp_path):
    text = "0 BEGIN PGM 12 MM\n1 TOOL CALL 1 Z S3000\n2 L X+10 Y+0 FMAX\n3 END PGM 12 MM\n"
    for name in ("prog.h", "prog.txt"):
        with pytest.raises(ToolpathError, match="Heidenhain conversational") as e:
            read_toolpath(_write(tmp_path, name, text))
        assert e.value.line == 1


def test_sinumerik_harmless_words_are_ignored(tmp_path):
    p = _write(
        tmp_path,
        "s.mpf",
        'T="BALL_6" D1\nMSG("roughing")\nG500 G17 G90 G710\nTRAORI\nORIWKS\nCYCLE832(0.01,_ORI_FINISH,1)\n'
        "SOFT FFWON COMPCAD\nG0 X0 Y0 Z20 A3=0 B3=0 C3=1\nG1 Z0 F1000\nX10 A3=0 B3=0.1736482 C3=0.9848078\nTRAFOOF\nM30\n",
    )
    df = read_toolpath(p)
    assert df.height == 3 and df["feed"].to_list() == [None, 1.0, 1.0]
    np.testing.assert_allclose(df.select("i", "j", "k").to_numpy()[2], [0, 0.1736482, 0.9848078], atol=1e-7)


# ------------------------------------------------------------------ rs274 oracle
@pytest.mark.skipif(not rs274_oracle.available(), reason="LinuxCNC's rs274 (Debian linuxcnc-uspace) is not installed")
@pytest.mark.parametrize("name", ["linuxcnc_arcs.ngc", "linuxcnc_g93.ngc", "linuxcnc_full_circles.ngc"])
def test_gcode_rows_follow_the_linuxcnc_interpreter(tmp_path, name):
    """Every canonical move of rs274 ends at the last row of its block, with
    the oracle's feed (mm/min, also for G93 inverse time) wherever the block
    moves X, Y or Z; every ARC_FEED's rows lie on the oracle's circle and
    sweep its direction and turns (benchmarks/rs274_oracle.py)."""
    src = tmp_path / name
    src.write_text((DIA / name).read_text())
    oracle = rs274_oracle.run(src, tmp_path)
    assert oracle.error is None and oracle.moves
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToolpathWarning)
        df = read_toolpath(src, reversal_angle=None, travel=Machine.mikron_ucp710())  # G93: A/C move
        j = read_gcode_joints(src)
    assert rs274_oracle.disagreements(oracle.moves, j) == []
    assert df.height == j.height


def test_the_oracle_comparison_catches_a_misread_move():
    """The comparison itself can fail: a row moved by 1e-3 mm, a feed off by
    1 mm/min and a missing block are each reported."""
    j = pl.DataFrame(
        {
            "line": [1, 2, 3],
            "X": [1.0, 10.0, 10.0],
            "Y": [0.0, 0.0, 5.0],
            "Z": [0.0] * 3,
            "A": [0.0] * 3,
            "C": [0.0] * 3,
            "feed": [None, 1.0, 1.0],
        }
    )
    mv = rs274_oracle.CanonicalMove
    good = [
        mv("STRAIGHT_TRAVERSE", (1, 0, 0, 0, 0, 0), math.nan),
        mv("STRAIGHT_FEED", (10, 0, 0, 0, 0, 0), 1000.0),
        mv("STRAIGHT_FEED", (10, 5, 0, 0, 0, 0), 1000.0),
    ]
    assert rs274_oracle.disagreements(good, j) == []
    off = good[:2] + [mv("STRAIGHT_FEED", (10, 5.001, 0, 0, 0, 0), 1000.0)]
    assert [m for m in rs274_oracle.disagreements(off, j) if m.startswith("line 3: end")]
    slow = good[:2] + [mv("STRAIGHT_FEED", (10, 5, 0, 0, 0, 0), 999.0)]
    assert [m for m in rs274_oracle.disagreements(slow, j) if "feed" in m]
    assert rs274_oracle.disagreements(good[:2], j) == [
        "2 canonical moves, 3 blocks read (moves that go nowhere left out)"
    ]


# ------------------------------------------------------------------ fuzz (small; the 1e5 run is benchmarks/fuzz_readers.py)
def _mutate(text: str, rng: random.Random) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 4)):
        op = rng.random()
        at = rng.randrange(len(chars) + 1)
        if op < 0.3 and chars:
            del chars[min(at, len(chars) - 1)]
        elif op < 0.6:
            chars.insert(at, rng.choice("0123456789.-+,/$()%;=XYZIJKRFGABC \n"))
        elif op < 0.8 and chars:
            chars[min(at, len(chars) - 1)] = rng.choice("019.-,/E\nGOTCIRLEX")
        else:
            lines = "".join(chars).splitlines(keepends=True)
            if len(lines) > 1:
                i, k = rng.randrange(len(lines)), rng.randrange(len(lines))
                lines[i], lines[k] = lines[k], lines[i]
            chars = list("".join(lines))
    return "".join(chars)


def test_fuzz_only_toolpath_errors_come_out(tmp_path):
    rng = random.Random(15)
    seeds = [(p.suffix, p.read_text(encoding="utf-8-sig")) for p in sorted(DIA.iterdir()) if p.suffix != ".md"]
    n_ok = n_err = 0
    for k in range(600):
        ext, text = seeds[k % len(seeds)]
        p = tmp_path / f"f{ext}"
        p.write_text(_mutate(text, rng), encoding="utf-8")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ToolpathWarning)
                read_toolpath(p)
            n_ok += 1
        except ToolpathError:
            n_err += 1
    assert n_ok > 0 and n_err > 0


# ------------------------------------------------------------------ CLI and planner
def test_cli_format_flag_and_warnings_as_one_list(tmp_path, capsys, monkeypatch):
    import json

    import oga_rs
    from oga_rs.cli import main

    monkeypatch.setenv("COLUMNS", "200")
    tp = oga_rs.read_toolpath(oga_rs.cli.DEMO_PART).head(12)
    apt = oga_rs.write_toolpath(tp, tmp_path / "part.cl").read_text()
    part = _write(tmp_path, "part.prg", apt.replace("MULTAX/ON", "MULTAX/ON\nFOOBAR/1\nPAINT/PATH"))
    out = tmp_path / "sp.parquet"
    assert main(["plan", str(part), "-o", str(out)]) == 0  # '.prg' says nothing: read by its content
    capsys.readouterr()
    assert main(["plan", str(part), "--format", "gcode", "-o", str(out), "--overwrite"]) == 1  # told wrong: refused
    assert "unknown control keyword UNITS" in capsys.readouterr().out
    assert main(["--json", "plan", str(part), "--format", "apt", "-o", str(out), "--overwrite"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["warnings"]) == 1 and "FOOBAR (line" in info["warnings"][0]
    assert main(["plan", str(part), "--format", "apt", "-o", str(out), "--overwrite"]) == 0
    text = capsys.readouterr().out
    assert "1 reader warning(s):" in text and "FOOBAR" in text and "UserWarning" not in text


def test_planner_takes_the_new_columns_and_rapid_rows(machine):
    from oga_rs.planning import plan

    df = read_toolpath(DIA / "camworks.apt")
    assert {"motion", "operation"} <= set(df.columns)
    sp = plan(machine, df, feed=3.0)
    assert sp.height > 0 and np.isfinite(sp.select("X", "Y", "Z", "A", "C").to_numpy()).all()


def test_setpoints_outside_the_travel_are_refused_with_the_numbers():
    import oga_rs
    from oga_rs.planning import plan

    text = (ROOT / "fixtures" / "machines" / "mikron_ucp710.toml").read_text()
    assert "z_range = [-500.0, 0.0]" in text
    tp = read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yz_3axis.cl")
    assert plan(oga_rs.Machine.mikron_ucp710(), tp).height > 0  # inside the bundled travel
    short = oga_rs.Machine.from_toml_text(text.replace("z_range = [-500.0, 0.0]", "z_range = [-80.0, 0.0]"))
    with pytest.raises(ValueError, match=r"Z = -?\d+\.\d+ mm leaves the travel \[-80, 0\] mm .*spans Z -100\.000"):
        plan(short, tp)
    with pytest.raises(ValueError, match="kinematics.x_range"):
        oga_rs.Machine.from_toml_text(text.replace("x_range = [-355.0, 355.0]", "x_range = [355.0, -355.0]"))


@pytest.mark.parametrize(
    "name, text, line",
    [
        # found by benchmarks/fuzz_readers.py: a CIRCLE's end point of 1.4e238 overflowed (OverflowError)
        (
            "huge.cl",
            "MULTAX/ON\nGOTO/20,0,-1,0,0,1\nCIRCLE/0,0,-1,0,0,1,20\nGOTO/14.142135E237,14.1421356237,-1\n",
            4,
        ),
        ("huge.ngc", "G21 G90 G94\nG1 X0 Y0 Z0 F100\nG1 X" + "9" * 400 + " Y1\n", 3),
    ],
)
def test_numbers_out_of_range_are_refused_with_the_line(tmp_path, name, text, line):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ToolpathError, match="out of range") as e:
        read_toolpath_with_warnings(p)
    assert e.value.line == line
