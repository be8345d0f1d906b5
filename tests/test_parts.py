"""Bundled parts (fixtures/parts): the thesis-like part of Ch.3 §1.1 / App. B
and a genuine 5-axis part; curvature portions of Algorithm 1 (§2.3.6.1)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from oga_rs import read_toolpath
from oga_rs.geometry import (
    C0,
    arc_length,
    cc_from_cl_ball,
    chordal_deviation,
    cl_from_cc_ball,
    polyline_curvature,
    portions,
    tool_axis,
)

ROOT = Path(__file__).resolve().parents[1]
PARTS = ROOT / "fixtures" / "parts"
NAMES = ("thesis_like_yza", "thesis_like_yz_3axis", "freeform_5axis")
R = 5.0
TOL = 1e-4
#: Δs^h of the nine OGA(a) horizons printed under Table 3.4 (mm).
THESIS_HORIZONS = (8.3126, 10.7076, 12.9685, 17.1182, 13.5307, 11.2934, 9.5413, 8.8023, 8.7577)
NINE_KINDS = [
    "linear",
    "concave_increasing",
    "concave_decreasing",
    "linear",
    "convex_increasing",
    "convex_decreasing",
    "linear",
    "concave_increasing",
    "concave_decreasing",
]


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("generate_parts", PARTS / "generate_parts.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["generate_parts"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def built(gen):
    return {p.name: p for p in gen.build_all()}


def _load(name):
    cl = read_toolpath(PARTS / f"{name}.cl")
    cc = pl.read_csv(PARTS / f"{name}_cc.csv")
    return cl, cc


def test_generator_is_deterministic(gen, built, tmp_path):
    """Regenerating (in this process, from nothing) gives the committed files byte for byte."""
    assert tuple(built) == gen.PART_NAMES
    paths = gen.generate(tmp_path, parts=list(built.values()))
    assert sorted(p.name for p in paths) == sorted([f"{n}.cl" for n in NAMES] + [f"{n}_cc.csv" for n in NAMES])
    for p in paths:
        assert p.read_bytes() == (PARTS / p.name).read_bytes(), p.name
    with pytest.raises(FileExistsError):
        gen.generate(tmp_path)  # never overwrites without force


@pytest.mark.parametrize("name", NAMES)
def test_part_parses_and_matches_cc_file(name):
    cl, cc = _load(name)
    assert cc.columns == ["block", "cc_x", "cc_y", "cc_z", "n_x", "n_y", "n_z", "curvature"]
    assert cl.height == cc.height and cc["block"].to_list() == list(range(cl.height))
    assert cl["feed"].unique().to_list() == [3.0]  # F_prog = 3 m/min
    u = cl.select("i", "j", "k").to_numpy()
    n = cc.select("n_x", "n_y", "n_z").to_numpy()
    p_cc = cc.select("cc_x", "cc_y", "cc_z").to_numpy()
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-11)
    # ball tool (1.1): C_L = C_C + r (n - u)
    np.testing.assert_allclose(cl.select("x", "y", "z").to_numpy(), cl_from_cc_ball(p_cc, n, u, R), atol=2e-8)
    np.testing.assert_allclose(cc_from_cl_ball(cl.select("x", "y", "z").to_numpy(), n, u, R), p_cc, atol=2e-8)


@pytest.mark.parametrize("name", NAMES)
def test_chordal_tolerance(name, built):
    """CAM tolerance 1e-4 mm (App. B): the C_L polyline stays within it of the
    C_L curve the CC points come from (200 samples per chord), and the files
    agree with the model."""
    part = built[name]
    dev = chordal_deviation(part.cl_curve, part.param, samples=200)
    assert dev.max() <= TOL
    assert dev.max() > 0.9 * TOL  # the points are not needlessly dense
    cl, _ = _load(name)
    np.testing.assert_allclose(cl.select("x", "y", "z").to_numpy(), part.cl, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_chordal_tolerance_from_file_alone(name):
    """A coarse cross-check independent of the generator: the sagitta L²κ/8
    of each chord, κ from the circles through neighbouring C_L points. The
    three-point circle is only an estimate where κ varies fast or the steps
    change length, so: chords whose neighbours are within 20 % of their
    length (> 95 % of them), and 20 % slack."""
    cl, _ = _load(name)
    p = cl.select("x", "y", "z").to_numpy()
    k = polyline_curvature(p)
    L = np.linalg.norm(np.diff(p, axis=0), axis=1)
    before = np.r_[1.0, L[1:] / L[:-1]]
    after = np.r_[L[:-1] / L[1:], 1.0]
    even = (np.maximum(before, 1 / before) < 1.2) & (np.maximum(after, 1 / after) < 1.2)
    assert even.mean() > 0.95
    sag = L**2 * np.maximum(k[:-1], k[1:]) / 8
    assert sag[even].max() <= 1.2 * TOL


def test_thesis_like_yza_geometry():
    cl, cc = _load("thesis_like_yza")
    u = cl.select("i", "j", "k").to_numpy()
    n = cc.select("n_x", "n_y", "n_z").to_numpy()
    # only Y, Z, A move: the profile and the tool axis stay in the Y-Z plane (C constant)
    assert np.all(cl["x"].to_numpy() == 0.0) and np.all(cc["cc_x"].to_numpy() == 0.0)
    assert np.all(u[:, 0] == 0.0)
    a = np.degrees(np.arctan2(u[:, 1], u[:, 2]))  # A with C = 0: u = (0, sin A, cos A)
    assert a.max() == pytest.approx(5.0, abs=1e-6)  # flat start: A = tilt
    assert -70 < a.min() < -50  # inside the A range [-120, 30] of the machine file
    # tilt 5°, yaw 0: angle(n, u) = 5° and u leans towards the feed direction ((1.14)-(1.16))
    np.testing.assert_allclose(np.sum(n * u, axis=1), math.cos(math.radians(5)), atol=1e-10)
    p_cc = cc.select("cc_x", "cc_y", "cc_z").to_numpy()
    f = np.diff(p_cc, axis=0)
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    assert np.all(np.sum(f * u[1:], axis=1) > 0)
    # length ≈ 101 mm (Table 3.4: s_end = 101 mm)
    assert arc_length(p_cc)[-1] == pytest.approx(101.03, abs=0.01)
    assert arc_length(cl.select("x", "y", "z").to_numpy())[-1] == pytest.approx(101.03, abs=0.01)
    assert 500 <= cl.height <= 700


def test_thesis_like_yza_nine_portions():
    """Algorithm 1 with C0 = 0.02 mm⁻¹ finds the nine portions of Fig 3.10,
    S1 linear, S2/S3 concave, S4 linear, S5/S6 convex, S7 linear, S8/S9 concave,
    with lengths near the Δs^h under Table 3.4."""
    cl, cc = _load("thesis_like_yza")
    k = cc["curvature"].to_numpy()
    s = arc_length(cc.select("cc_x", "cc_y", "cc_z").to_numpy())
    por = portions(k, s, c0=C0)
    assert por["kind"].to_list() == NINE_KINDS
    np.testing.assert_allclose(por["length"].to_numpy(), THESIS_HORIZONS, atol=0.2)
    assert por["length"].sum() == pytest.approx(s[-1])
    peaks = por["peak"].to_numpy()[[1, 4, 7]]
    np.testing.assert_allclose(peaks, [0.08, -0.07, 0.09], atol=1e-5)
    assert np.all((np.abs(peaks) > 2 * C0) & (np.abs(peaks) < 1 / R))  # well above C0, no gouging
    # the same nine portions from the discrete curvature of the C_L points alone
    p_cl = cl.select("x", "y", "z").to_numpy()
    n = cc.select("n_x", "n_y", "n_z").to_numpy()
    por_cl = portions(polyline_curvature(p_cl, normal=n), arc_length(p_cl))
    assert por_cl["kind"].to_list() == NINE_KINDS
    # concave = bending towards +n: the sign of the CC polyline curvature agrees
    kd = polyline_curvature(cc.select("cc_x", "cc_y", "cc_z").to_numpy(), normal=n)
    curved = np.abs(k) > C0
    assert np.all(np.sign(kd[curved]) == np.sign(k[curved]))


def test_thesis_like_yz_3axis():
    cl, cc = _load("thesis_like_yz_3axis")
    np.testing.assert_array_equal(cl.select("i", "j", "k").to_numpy(), np.tile([0.0, 0.0, 1.0], (cl.height, 1)))
    _, cc5 = _load("thesis_like_yza")
    # the same profile: same curvature at the same arc length
    s3 = arc_length(cc.select("cc_x", "cc_y", "cc_z").to_numpy())
    s5 = arc_length(cc5.select("cc_x", "cc_y", "cc_z").to_numpy())
    assert s3[-1] == pytest.approx(s5[-1], abs=1e-4)
    assert portions(cc["curvature"].to_numpy(), s3)["kind"].to_list() == NINE_KINDS
    np.testing.assert_allclose(np.interp(s5, s3, cc["cc_z"].to_numpy()), cc5["cc_z"].to_numpy(), atol=2e-3)


def test_freeform_5axis_moves_a_and_c():
    cl, cc = _load("freeform_5axis")
    assert 500 <= cl.height <= 3000
    u = cl.select("i", "j", "k").to_numpy()
    n = cc.select("n_x", "n_y", "n_z").to_numpy()
    np.testing.assert_allclose(np.sum(n * u, axis=1), math.cos(math.radians(12)), atol=1e-10)  # tilt 12°
    a = np.degrees(np.arccos(u[:, 2]))
    c = np.degrees(np.unwrap(np.arctan2(u[:, 0], u[:, 1])))
    assert a.max() - a.min() > 5.0  # the normal's variation moves A
    assert a.max() < 30.0  # reachable with A in [-120, 30]
    assert c.max() - c.min() > 360.0  # C follows the feed direction round the spiral
    # a doubly curved surface: the normal tilts both ways
    assert np.ptp(n[:, 0]) > 0.2 and np.ptp(n[:, 1]) > 0.2


# ------------------------------------------------------------------ geometry helpers
def test_tool_axis_convention():
    f = np.array([[0.0, 1.0, 0.0]])
    n = np.array([[0.0, 0.0, 1.0]])
    u = tool_axis(f, n, 5.0)
    np.testing.assert_allclose(u, [[0.0, math.sin(math.radians(5)), math.cos(math.radians(5))]])
    # yaw rotates the tilted axis about n (right hand): 90° brings it onto n∧f = -x... n×f = (-1, 0, 0)
    u = tool_axis(f, n, 5.0, 90.0)
    np.testing.assert_allclose(u, [[-math.sin(math.radians(5)), 0.0, math.cos(math.radians(5))]], atol=1e-15)
    # (1.17) recovers n from (f, u) when the yaw is zero
    u = tool_axis(f, n, 5.0)
    fu = np.cross(f, u)
    n_est = np.cross(fu / np.linalg.norm(fu), f)
    np.testing.assert_allclose(n_est, n, atol=1e-15)


def test_portions_synthetic():
    s = np.linspace(0, 10, 101)
    k = np.zeros_like(s)
    k[20:41] = 0.05 * np.sin(np.linspace(0, np.pi, 21))  # concave bump
    k[60:81] = -0.05 * np.sin(np.linspace(0, np.pi, 21))  # convex bump
    por = portions(k, s)
    assert por["kind"].to_list() == [
        "linear",
        "concave_increasing",
        "concave_decreasing",
        "linear",
        "convex_increasing",
        "convex_decreasing",
        "linear",
    ]
    # shared boundaries i1..i8, lengths add up
    assert por["i_start"].to_list()[1:] == por["i_end"].to_list()[:-1]
    assert por["length"].sum() == pytest.approx(10.0)
    # a trajectory starting at a curvature peak has no increasing part
    por = portions(np.array([0.1, 0.08, 0.05, 0.0, 0.0]), np.arange(5.0))
    assert por["kind"].to_list() == ["concave_decreasing", "linear"]
    with pytest.raises(ValueError):
        portions(np.zeros(3), np.zeros(4))
