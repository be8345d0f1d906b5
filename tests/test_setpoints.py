"""The setpoint table is checked once per call chain (plan -> simulate ->
contour error -> search), and the options the core parses are refused by the
core with the field's name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import Setpoints, search
from oga_rs import setpoints as setpoints_module

PART = Path(__file__).resolve().parents[1] / "fixtures" / "parts" / "thesis_like_yza.cl"


@pytest.fixture(scope="module")
def planned(machine):
    """The first 30 blocks of the thesis-like part at Te = 6 ms."""
    return oga_rs.plan(machine, oga_rs.read_toolpath(PART).head(30), feed=3.0)


def test_checked_arrays_are_the_table_columns(machine, planned):
    sp = Setpoints.of(planned, machine.axes)
    assert Setpoints.of(sp) is sp and Setpoints.of(sp, machine.axes) is sp
    assert sp.q.flags.c_contiguous and sp.q.dtype == np.float64
    np.testing.assert_array_equal(sp.q, planned.select(machine.axes).to_numpy())
    np.testing.assert_array_equal(sp.column("Z"), planned["Z"].to_numpy())
    assert sp.te == pytest.approx(machine.te, rel=1e-9)
    assert len(sp) == planned.height
    assert sp.moving() == search.moving_axes(planned)
    assert set(sp.moving()) >= {"Y", "Z"}


def test_bad_tables_are_refused_naming_column_and_sample(machine, planned):
    with pytest.raises(TypeError, match="polars DataFrame.*got ndarray"):
        Setpoints.of(planned.to_numpy(), machine.axes)
    with pytest.raises(ValueError, match=r"lacks column\(s\) \['C'\]"):
        Setpoints.of(planned.drop("C"), machine.axes)
    bad = planned.with_columns(pl.when(pl.int_range(pl.len()) == 7).then(np.nan).otherwise(pl.col("A")).alias("A"))
    with pytest.raises(ValueError, match=r"`setpoints.A` at sample 7: not finite"):
        Setpoints.of(bad, machine.axes)
    jitter = planned.with_columns(pl.when(pl.int_range(pl.len()) == 5).then(pl.col("t") + 1e-4).otherwise(pl.col("t")))
    with pytest.raises(ValueError, match="`t` at sample 5: non-uniform"):
        Setpoints.of(jitter, machine.axes)
    sp = Setpoints.of(planned, machine.axes)
    with pytest.raises(ValueError, match="checked for the joints X, Y, Z, A, C, not X, Y, Z, B, C"):
        Setpoints.of(sp, ("X", "Y", "Z", "B", "C"))
    with pytest.raises(ValueError, match="unknown axis name 'W'"):
        sp.search_axes(("Y", "W"))


def test_a_search_checks_the_table_once(machine, planned, monkeypatch):
    """One search call: one check of the table (it used to be converted and
    checked in four places of the search and three of the simulation)."""
    calls = []
    original = setpoints_module.sample_period

    def counting(t, name="t"):
        calls.append(name)
        return original(t, name)

    monkeypatch.setattr(setpoints_module, "sample_period", counting)
    res = search.fixed(machine, planned)
    assert calls == ["t"]
    assert np.isfinite(res.mean_abs_um) and res.mean_abs_um > 0


def test_a_checked_table_gives_the_same_bits(machine, planned):
    sp = Setpoints.of(planned, machine.axes)
    a = oga_rs.simulate(machine, planned, axes=("Y", "Z", "A"))
    b = oga_rs.simulate(machine, sp, axes=("Y", "Z", "A"))
    assert a.equals(b)
    ca = oga_rs.contour_error(machine, planned, a)
    cb = oga_rs.contour_error(machine, sp, b)
    assert ca.equals(cb)
    ra, rb = search.fixed(machine, planned), search.fixed(machine, sp)
    assert ra.mean_abs_um == rb.mean_abs_um
    assert ra.schedule.equals(rb.schedule)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda m, tp: oga_rs.plan(m, tp, feed=3.0, method="lp"), "method"),
        (lambda m, tp: oga_rs.plan(m, tp, feed=3.0, interpolation="cubic"), "interpolation"),
        (lambda m, tp: oga_rs.plan(m, tp, feed=3.0, flips="ignore"), "flips"),
    ],
)
def test_plan_options_are_refused_by_the_core_naming_the_field(machine, call, field):
    tp = oga_rs.read_toolpath(PART).head(5)
    with pytest.raises(ValueError, match=f"`{field}`"):
        call(machine, tp)


def test_search_and_tool_options_are_refused_by_the_core(machine, planned):
    with pytest.raises(ValueError, match="combination"):
        search.oga_b(machine, planned, config=search.OgaConfig(combination="greedy"))
    with pytest.raises(ValueError, match='unknown tool kind "cone"'):
        oga_rs.Tool("cone", 2.0, 1.0)
    assert oga_rs.Tool("cylindrical", 3.0, 0.0).kind == "flat"
    assert search.COMBINATIONS == ("auto", "exhaustive", "descent")
    assert search.OgaConfig().exhaustive_limit == oga_rs._core.EXHAUSTIVE_LIMIT > 0


def test_a_bad_motion_code_is_refused_naming_the_block(machine):
    tp = oga_rs.read_toolpath(PART).head(5)
    cl_u = np.ascontiguousarray(tp.select("x", "y", "z", "i", "j", "k").to_numpy())
    codes = np.array([0, 1, 0, 3, 0], dtype=np.uint8)
    with pytest.raises(ValueError, match=r"`motion`: block 3: code 3 \(0 feed, 1 rapid\)"):
        oga_rs._core.plan(machine._core, cl_u, np.full(5, np.nan), 3.0, motion=codes)
