"""Toolpath I/O: APT/CL, ISO G-code, CSV, Parquet (thesis Ch.1 §2.4: a G1
tool path is a series of (C_L, u) blocks)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import oga_rs
from oga_rs import read_toolpath, write_toolpath
from oga_rs.io import ToolpathError, read_gcode_joints
from oga_rs.kinematics import fkt

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures" / "toolpaths"
PARTS = ROOT / "fixtures" / "parts"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_public_api():
    assert oga_rs.read_toolpath is read_toolpath
    assert oga_rs.write_toolpath is write_toolpath
    assert issubclass(ToolpathError, ValueError)


# ------------------------------------------------------------------ APT / CL
def test_apt_good():
    df = read_toolpath(FIX / "good.cl")
    assert df.columns == ["block", "line", "x", "y", "z", "i", "j", "k", "feed", "motion", "operation"]
    assert df["motion"].to_list() == ["rapid"] + ["feed"] * 5
    assert df["operation"].to_list() == [None] * 6
    assert df["block"].to_list() == list(range(6))
    # the continued GOTO is reported at the line where it starts
    assert df["line"].to_list() == [11, 13, 14, 16, 19, 21]
    assert df["x"].to_list() == [0.0, 0.0, 1.0, 2.0, 3.0, 4.0]
    assert df["feed"].to_list() == [None, 3.0, 3.0, 3.0, 1.5, 2.0]  # RAPID → null; FEDRAT/f, MMPM
    u = df.select("i", "j", "k").to_numpy()
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-15)  # normalised
    np.testing.assert_allclose(u[-1], u[-2])  # three-value GOTO keeps the last programmed axis
    np.testing.assert_allclose(u[3], [0.0, math.sin(math.radians(10)), math.cos(math.radians(10))], atol=1e-7)


def test_apt_inches_ipm_and_tlaxis():
    df = read_toolpath(FIX / "good_inches.cl")
    np.testing.assert_allclose(df["x"].to_numpy(), [0.0, 25.4, 50.8])
    np.testing.assert_allclose(df["y"].to_numpy(), [0.0, 0.0, 25.4])
    # FEDRAT/IPM,100 → 2.54 m/min; a bare FEDRAT/50 is in the file units (in/min)
    np.testing.assert_allclose(df["feed"].to_numpy(), [2.54, 2.54, 1.27])
    np.testing.assert_allclose(df.select("i", "j", "k").to_numpy()[1], [0.0, 0.6, 0.8])


def test_apt_format_argument_and_extension(tmp_path):
    p = tmp_path / "prog.txt"
    p.write_text((FIX / "good.cl").read_text())
    assert read_toolpath(p).height == 6  # told by the content
    q = tmp_path / "prog.xyz"
    q.write_text("nothing a reader knows\n")
    with pytest.raises(ValueError, match="format"):
        read_toolpath(q)
    assert read_toolpath(p, format="apt").height == 6
    assert read_toolpath(p, format="cl").height == 6


def test_apt_per_revolution_feed_refused(tmp_path):
    p = _write(tmp_path, "f.cl", "UNITS/MM\nFEDRAT/MMPR,0.1\nGOTO/0,0,0\n")
    with pytest.raises(ToolpathError, match="per-revolution") as e:
        read_toolpath(p)
    assert e.value.line == 2


def test_apt_unknown_statement_warns(tmp_path):
    p = _write(tmp_path, "w.cl", "UNITS/MM\nFOOBAR/1,2\nGOTO/0,0,0\nGOTO/1,0,0\n")
    with pytest.warns(UserWarning, match=r"FOOBAR \(line 2\)"):
        assert read_toolpath(p).height == 2


@pytest.mark.parametrize(
    "name, line, match",
    [
        ("bad_number.cl", 16, "malformed number '0.1O'"),
        ("bad_missing.cl", 4, "GOTO needs 3 .* got 5"),
        ("bad_axis.cl", 4, "not a unit vector"),
        ("bad_units.cl", 2, "unknown units 'FEET'"),
        ("mixed_units.cl", 5, "unit mismatch"),
        ("reversal.cl", 6, "reversal spike"),
        ("bad_number_joint.nc", 9, "cannot parse"),
        ("bad_missing.nc", 3, "missing field: Z"),
        ("bad_axis_vector.mpf", 10, "not a unit vector"),
        ("mixed_units.nc", 4, "unit mismatch"),
        ("bad_number.csv", 6, "malformed number '0..2'"),
        ("bad_missing.csv", 5, "missing field"),
        ("bad_axis.csv", 3, "not a unit vector"),
        ("bad_missing_column.csv", None, "missing column"),
        ("bad_axis.parquet", 3, "not a unit vector"),
    ],
)
def test_malformed_twins_name_file_and_line(name, line, match):
    with pytest.raises(ToolpathError, match=match) as e:
        read_toolpath(FIX / name)
    assert e.value.line == line
    assert e.value.path == str(FIX / name)
    assert str(e.value).startswith(f"{FIX / name}:{line}:" if line else f"{FIX / name}:")


def test_good_twins_parse():
    for name in ("good.cl", "good_inches.cl", "good_vector.mpf", "good_inch.nc", "good.csv", "good.parquet"):
        assert read_toolpath(FIX / name).height > 0
    assert read_toolpath(FIX / "good_joint.nc", travel=oga_rs.Machine.mikron_ucp710()).height == 6


def test_unit_tolerance_normalises_small_deviation(tmp_path):
    p = _write(tmp_path, "u.cl", "GOTO/0,0,0,0,0,1.0009\nGOTO/1,0,0,0,0,0.9991\n")
    np.testing.assert_allclose(read_toolpath(p)["k"].to_numpy(), [1.0, 1.0])
    p = _write(tmp_path, "u2.cl", "GOTO/0,0,0,0,0,1\nGOTO/1,0,0,0,0,1.0011\n")
    with pytest.raises(ToolpathError, match="unit vector") as e:
        read_toolpath(p)
    assert e.value.line == 2


def test_duplicates_dropped_with_count():
    with pytest.warns(UserWarning, match="dropped 3 duplicate consecutive blocks"):
        df = read_toolpath(FIX / "duplicates.cl")
    assert df["line"].to_list() == [3, 5, 8, 9]  # a pure reorientation is not a duplicate
    assert df["block"].to_list() == [0, 1, 2, 3]


def test_reversal_check_can_be_disabled_and_rapids_are_exempt(tmp_path):
    assert read_toolpath(FIX / "reversal.cl", reversal_angle=None).height == 5
    # plunge, cut, retract: the rapid retract straight back up is no spike
    p = _write(tmp_path, "r.cl", "RAPID\nGOTO/0,0,10\nFEDRAT/1000\nGOTO/0,0,0\nGOTO/0,0,5\n")
    with pytest.raises(ToolpathError, match="reversal"):
        read_toolpath(p)
    p = _write(tmp_path, "r2.cl", "FEDRAT/1000\nGOTO/0,0,0\nGOTO/5,0,0\nRAPID\nGOTO/5,0,10\nRAPID\nGOTO/5,0,0\n")
    assert read_toolpath(p).height == 4
    # 169° is still a legal sharp corner
    c, s = math.cos(math.radians(169)), math.sin(math.radians(169))
    p = _write(tmp_path, "r3.cl", f"GOTO/0,0,0\nGOTO/1,0,0\nGOTO/{1 + c},{s},0\n")
    assert read_toolpath(p).height == 3


# ------------------------------------------------------------------ G-code
def test_gcode_joint_form_is_read_through_the_machine_or_refused():
    # Joint blocks program machine axes: once A or C is off zero, X, Y, Z are
    # not C_L. Read as C_L they would put the tool elsewhere, so without a
    # machine the file is refused naming the first such line (line 8: A5) ...
    with pytest.raises(ToolpathError, match="machine axes, not the tool tip") as e:
        read_toolpath(FIX / "good_joint.nc")
    assert e.value.line == 8
    # ... and with one, the rows are its FKT of the programmed joints (ARCHITECTURE.md's
    # A/C chain), which the planner then follows (the A, C columns)
    m = oga_rs.Machine.mikron_ucp710()
    df = read_toolpath(FIX / "good_joint.nc", travel=m)
    j = read_gcode_joints(FIX / "good_joint.nc")
    assert j.columns == ["block", "line", "X", "Y", "Z", "A", "C", "feed", "motion"]
    q = j.select("X", "Y", "Z", "A", "C").to_numpy()
    np.testing.assert_allclose(df.select("x", "y", "z", "i", "j", "k").to_numpy(), fkt(m, q), atol=1e-12)
    np.testing.assert_array_equal(df.select("A", "C").to_numpy(), q[:, 3:])
    assert not np.allclose(df.select("x", "y", "z").to_numpy(), q[:, :3])  # not the programmed X, Y, Z
    A, C = np.radians(j["A"].to_numpy()), np.radians(j["C"].to_numpy())
    u = np.column_stack([np.sin(A) * np.sin(C), np.sin(A) * np.cos(C), np.cos(A)])
    np.testing.assert_allclose(df.select("i", "j", "k").to_numpy(), u, atol=1e-15)
    assert j["A"].to_list() == [0.0, 0.0, 5.0, 10.0, 10.0, -5.0]  # modal A, compact "G1X4.Y1.5..." block
    assert j["C"].to_list() == [0.0, 0.0, 0.0, 90.0, 180.0, 180.0]
    assert j["feed"].to_list() == [None, 3.0, 3.0, 3.0, 1.5, 1.5]  # G0 null; F mm/min → m/min, modal
    assert j["line"].to_list() == [6, 7, 8, 9, 10, 11]


def test_gcode_tool_vector_form():
    df = read_toolpath(FIX / "good_vector.mpf")
    u = df.select("i", "j", "k").to_numpy()
    np.testing.assert_allclose(u[0], [0, 0, 1])
    np.testing.assert_allclose(u[3], [0.0, 0.1736482, 0.9848078], atol=1e-7)  # A3 omitted → 0
    np.testing.assert_allclose(u[4], u[3])  # no vector word: orientation kept
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-15)
    assert df["feed"].to_list() == [None, 3.0, 3.0, 3.0, 1.5, 1.5]
    with pytest.raises(ToolpathError, match="tool-vector"):
        read_gcode_joints(FIX / "good_vector.mpf")


def test_gcode_inches():
    df = read_toolpath(FIX / "good_inch.nc")
    np.testing.assert_allclose(df["x"].to_numpy(), [0.0, 25.4])
    np.testing.assert_allclose(df["feed"].to_numpy(), [2.54, 2.54])


@pytest.mark.parametrize(
    "text, line, match",
    [
        ("G21\nG1 X0 Y0 Z0 F100\nG2 X1 Y2 I1 J0\n", 3, "G2 arc.*not on the circle"),
        ("G21\nG91\nG1 X0 Y0 Z0 F100\n", 3, "incremental"),
        ("G21\nG1 X0 Y0 Z0 B10 F100\n", 2, "B axis"),
        ("G21\nG1 X0 Y0 Z0 A10 F100\nX1 A3=0 B3=0 C3=1\n", 3, "mixed"),
        ("G21\nX0 Y0 Z0\n", 2, "no motion mode"),
        ("G21\nG1 X0 Y0 Z0 F100\nX1 Y (comment\n", 3, "unclosed"),
        ("G21\nG1 X0 Y0 Z0 F100\nG1 XY10\n", 3, "cannot parse"),
        ("G21\nG1 X0 Y0 Z0 F0\n", 2, "feed must be positive"),
    ],
)
def test_gcode_refusals(tmp_path, text, line, match):
    p = _write(tmp_path, "p.nc", text)
    with pytest.raises(ToolpathError, match=match) as e:
        read_toolpath(p)
    assert e.value.line == line


def test_gcode_3axis_default_axis_and_dwell(tmp_path):
    p = _write(tmp_path, "p.ngc", "%\nO1\nG21 G90\nG1 X0 Y0 Z0 F600\nG4 P1.5\nX1 ; cut\n/ X2\nM30\n%\n")
    df = read_toolpath(p)
    assert df["x"].to_list() == [0.0, 1.0, 2.0]
    np.testing.assert_allclose(df.select("i", "j", "k").to_numpy(), [[0, 0, 1]] * 3)
    assert df["feed"].to_list() == [0.6, 0.6, 0.6]
    j = read_gcode_joints(p)
    assert j["A"].to_list() == [0.0, 0.0, 0.0]


# ------------------------------------------------------------------ CSV / Parquet
def test_csv_extra_columns_and_lines():
    df = read_toolpath(FIX / "good.csv")
    assert df.columns[:11] == ["block", "line", "x", "y", "z", "i", "j", "k", "feed", "motion", "operation"]
    assert df.columns[11:] == ["cc_x", "cc_y", "cc_z", "n_x", "n_y", "n_z"]
    assert df["line"].to_list() == [2, 3, 5, 6]  # the blank line 4 is skipped
    assert df["feed"].to_list() == [None, 3.0, 3.0, 1.5]
    assert df["cc_z"].to_list() == [-5.0, -5.0, -4.9, -4.8]


def test_parquet_rows():
    df = read_toolpath(FIX / "good.parquet")
    assert df["line"].to_list() == [1, 2, 3, 4]
    assert "n_z" in df.columns


# ------------------------------------------------------------------ writers
def _sample_path() -> pl.DataFrame:
    t = np.linspace(0, 1, 40)
    a = np.radians(20 * np.sin(3 * t))
    return pl.DataFrame(
        {
            "x": 30 * t,
            "y": 5 * np.sin(4 * t),
            "z": -2 * t**2,
            "i": np.sin(a) * 0.3,
            "j": np.sin(a) * math.sqrt(1 - 0.09),
            "k": np.cos(a),
            "feed": [None] + [3.0] * 20 + [1.5] * 19,
            "cc_x": 30 * t,
        }
    )


@pytest.mark.parametrize("fmt, ext", [("apt", "cl"), ("gcode", "mpf"), ("csv", "csv"), ("parquet", "parquet")])
def test_round_trip(tmp_path, fmt, ext):
    src = _sample_path()
    p = write_toolpath(src, tmp_path / f"out.{ext}")
    back = read_toolpath(p)
    assert back.height == src.height
    atol = 0.0 if fmt in ("csv", "parquet") else 1e-6
    for c in "xyz":
        np.testing.assert_allclose(back[c].to_numpy(), src[c].to_numpy(), atol=atol, rtol=0)
    u = src.select("i", "j", "k").to_numpy()
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    np.testing.assert_allclose(back.select("i", "j", "k").to_numpy(), u, atol=max(atol, 1e-15) * 10)
    assert back["feed"].to_list() == src["feed"].to_list()
    if fmt in ("csv", "parquet"):
        assert back["cc_x"].to_list() == src["cc_x"].to_list()  # extra columns kept
    assert back["block"].to_list() == list(range(src.height))


def test_round_trip_bundled_part_through_gcode_and_apt(tmp_path):
    part = read_toolpath(PARTS / "freeform_5axis.cl")
    for fmt in ("gcode", "apt"):
        p = write_toolpath(part, tmp_path / f"p.{fmt}", format=fmt, decimals=8)
        back = read_toolpath(p, format=fmt)
        np.testing.assert_allclose(
            back.select("x", "y", "z", "i", "j", "k").to_numpy(),
            part.select("x", "y", "z", "i", "j", "k").to_numpy(),
            atol=1e-8,
            rtol=0,
        )
        assert back["feed"].to_list() == part["feed"].to_list()


def test_gcode_writer_keeps_blocks_that_only_change_feed(tmp_path):
    df = pl.DataFrame(
        {
            "x": [0.0, 1.0, 1.0],
            "y": [0.0] * 3,
            "z": [0.0] * 3,
            "i": [0.0] * 3,
            "j": [0.0] * 3,
            "k": [1.0] * 3,
            "feed": [3.0, 3.0, 1.0],
        }
    )
    p = write_toolpath(df, tmp_path / "f.nc")
    assert len([ln for ln in p.read_text().splitlines() if ln.startswith("N")]) == 3
    with pytest.warns(UserWarning, match="dropped 1 duplicate"):
        assert read_toolpath(p).height == 2


def test_write_never_overwrites(tmp_path):
    src = _sample_path()
    p = write_toolpath(src, tmp_path / "o.cl")
    before = p.read_bytes()
    for fmt in ("apt", "gcode", "csv", "parquet"):
        with pytest.raises(FileExistsError):
            write_toolpath(src.head(3), p, format=fmt)
    assert p.read_bytes() == before
    write_toolpath(src.head(3), p, overwrite=True)
    assert read_toolpath(p).height == 3
    assert [q.name for q in tmp_path.iterdir()] == ["o.cl"]  # no temporary left behind


def test_writer_needs_columns(tmp_path):
    with pytest.raises(ValueError, match="lacks column"):
        write_toolpath(pl.DataFrame({"x": [0.0]}), tmp_path / "a.csv")
    with pytest.raises(ValueError, match="format"):
        write_toolpath(_sample_path(), tmp_path / "a.xyz")


def test_apt_writer_output_shape(tmp_path):
    p = write_toolpath(
        _sample_path().head(3), tmp_path / "a.cl", comments=["hello"], partno="P1", cutter=(10, 5, 0, 5, 0, 0, 100)
    )
    lines = p.read_text().splitlines()
    assert lines[:5] == [
        "$$ hello",
        "PARTNO/P1",
        "UNITS/MM",
        "CUTTER/10.000000,5.000000,0.000000,5.000000,0.000000,0.000000,100.000000",
        "MULTAX/ON",
    ]
    assert lines[5] == "RAPID" and lines[7] == "FEDRAT/MMPM,3000.0000" and lines[-1] == "FINI"
    assert lines[6].startswith("GOTO/0.000000,0.000000,0.000000,")


# ------------------------------------------------------------------ property: round trip of random paths
_paths = st.integers(min_value=2, max_value=30).flatmap(
    lambda n: st.tuples(
        st.lists(st.floats(0.01, 5.0), min_size=n, max_size=n),  # forward steps along x
        st.lists(st.floats(-2.0, 2.0), min_size=n, max_size=n),  # y slopes
        st.lists(st.floats(-2.0, 2.0), min_size=n, max_size=n),  # z slopes
        st.lists(st.floats(-60.0, 60.0), min_size=n, max_size=n),  # A-like angle
        st.lists(st.floats(-180.0, 180.0), min_size=n, max_size=n),  # C-like angle
        st.lists(st.one_of(st.none(), st.floats(0.1, 30.0)), min_size=n, max_size=n),
    )
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_paths, st.sampled_from(["apt", "gcode", "csv", "parquet"]))
def test_round_trip_property(tmp_path_factory, data, fmt):
    dx, sy, sz, A, C, feed = (np.array(v, dtype=float) if k < 5 else v for k, v in enumerate(data))
    x = np.cumsum(dx)
    y = np.cumsum(dx * sy)
    z = np.cumsum(dx * sz)
    a, c = np.radians(A), np.radians(C)
    df = pl.DataFrame(
        {
            "x": x,
            "y": y,
            "z": z,
            "i": np.sin(a) * np.sin(c),
            "j": np.sin(a) * np.cos(c),
            "k": np.cos(a),
            "feed": pl.Series(feed, dtype=pl.Float64),
        }
    )
    d = tmp_path_factory.mktemp("rt")
    p = write_toolpath(df, d / f"p.{ {'apt': 'cl', 'gcode': 'nc'}.get(fmt, fmt) }", decimals=7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # printed values may make two blocks equal
        back = read_toolpath(p, reversal_angle=None)
    if back.height == df.height:
        np.testing.assert_allclose(
            back.select("x", "y", "z").to_numpy(), df.select("x", "y", "z").to_numpy(), atol=1e-6, rtol=0
        )
        np.testing.assert_allclose(
            back.select("i", "j", "k").to_numpy(), df.select("i", "j", "k").to_numpy(), atol=1e-9, rtol=0
        )
        if fmt in ("csv", "parquet"):
            assert back["feed"].to_list() == df["feed"].to_list()
        else:
            got, want = back["feed"].to_numpy(), df["feed"].to_numpy()
            np.testing.assert_allclose(got, want, atol=1e-7, rtol=0)
    else:  # only printed-precision duplicates may disappear
        assert fmt in ("apt", "gcode") and back.height < df.height


_PLAIN = st.from_regex(r"\A[+-]?([0-9]{1,12}(\.[0-9]{0,12})?|\.[0-9]{1,12})([eE][+-]?[0-9]{1,2})?\Z")


@settings(max_examples=300, deadline=None)
@given(st.lists(_PLAIN, min_size=1, max_size=11), st.sampled_from(["", " ", "  ", "\t"]))
def test_plain_numbers_are_the_values_float_reads(tokens, blank):
    """The APT fast path (plain_numbers.rs) reads each plain decimal to the
    bits Python's float gives; one value beyond MAX_ABS_NUMBER makes the
    whole record go the checked way (None)."""
    from oga_rs import _core
    from oga_rs.io._common import MAX_ABS_NUMBER

    text = ",".join(f"{blank}{t}{blank}" for t in tokens)
    expected = [float(t) for t in tokens]
    got = _core.plain_numbers(text, MAX_ABS_NUMBER)
    if all(abs(v) <= MAX_ABS_NUMBER for v in expected):
        assert got is not None
        assert [v.hex() for v in got] == [v.hex() for v in expected]
    else:
        assert got is None


@pytest.mark.parametrize("field", ["", "inf", "nan", "1_0", "1.0D0", "5E", ".", "-", "X", "1 2", "1e400"])
def test_apt_circle_with_a_value_that_is_not_plain_is_read_the_checked_way(tmp_path, field):
    """A CIRCLE/ value outside the fast path's grammar gives what the
    checked path gives: the record read (a Fortran D exponent) or refused at
    the CIRCLE's line with the value named."""
    text = f"UNITS/MM\nGOTO/5,0,0,0,0,1\nCIRCLE/0,0,0,0,0,1,{field}\nGOTO/0,5,0,0,0,1\nFINI\n"
    p = _write(tmp_path, "c.apt", text)
    if field == "1.0D0":
        # read as radius 1 (the checked path's Fortran exponent), which the end point's circle refuses
        with pytest.raises(ToolpathError, match=r"c\.apt:4: CIRCLE \(line 3\): programmed radius 1 mm"):
            read_toolpath(p)
        return
    with pytest.raises(ToolpathError, match=r"c\.apt:3: "):
        read_toolpath(p)


def test_joint_form_3plus2_plans_on_the_programmed_axes(tmp_path):
    # A 3+2 program at A20 (a plunge along the tool axis, then cuts): the
    # planned machine axes pass through the programmed X, Y, Z, A. Read as C_L
    # (the old behaviour, with a warning) the plunge went to Z -244, not -150.
    p = _write(
        tmp_path,
        "p32.ngc",
        "G21 G90 G94 G17\nG0 X0 Y0 Z-100 A20 C0\nG0 Z-145\nG1 Z-150 F300\nG1 X30 F1500\nG1 Y10\nG1 X0\nG0 Z-100\nM30\n",
    )
    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(m, read_toolpath(p, travel=m), feed=3.0)
    got = {c: (sp[c].min(), sp[c].max()) for c in ("X", "Y", "Z", "A", "C")}
    want = {"X": (0, 30), "Y": (0, 10), "Z": (-150, -100), "A": (20, 20), "C": (0, 0)}
    for c, (lo, hi) in want.items():
        assert got[c] == (pytest.approx(lo, abs=1e-9), pytest.approx(hi, abs=1e-9)), c
