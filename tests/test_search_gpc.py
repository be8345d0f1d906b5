"""GPC + OGA(a4)/OGA(b4) (thesis Ch.4 §3.2, Table 4.3 f2b, Fig 4.15): the searches
drive the RST position controller with the global gain after it."""

import json
import os
import subprocess
import sys
from functools import reduce
from pathlib import Path

import numpy as np
import pytest

import oga_rs
from oga_rs import gpc, linear, search
from oga_rs.constraints import KINDS, utilisation

ROOT = Path(__file__).resolve().parents[1]
PART = ROOT / "fixtures" / "parts" / "thesis_like_yz_3axis.cl"
RST = gpc.design_table_4_5()
AXES = ("Y", "Z")


@pytest.fixture(scope="module")
def sp1ms(machine):
    """500 samples at Te = 1 ms from rest into the first curves of the 3-axis part."""
    return oga_rs.plan(machine, oga_rs.read_toolpath(PART).slice(6, 24), feed=3.0, te=0.001).head(500)


def _run(machine, sp, method, brute_force=False, **cfg):
    fn = search.oga_a if method == "a" else search.oga_b
    base = dict(p0=4, t0=1.0) if method == "a" else dict(p0=3, t0=0.05, horizon=10)
    return fn(
        machine,
        sp,
        gains="global",
        tilt_deg=0.0,
        axes=AXES,
        rst=RST,
        config=search.OgaConfig(kglobal_min=0.9, brute_force=brute_force, **{**base, **cfg}),
    )


def test_table_4_5_design_is_the_fixture_4_11():
    """The built-in (4.10) model and Table 4.5 give the RST of (4.11) (fixtures/expected/gpc_4_11.json)."""
    exp = json.loads((ROOT / "fixtures/expected/gpc_4_11.json").read_text())
    m410 = json.loads((ROOT / "fixtures/expected/linear_models.json").read_text())["eq_4_10"]
    assert list(gpc.EQ_4_10["a"]) == m410["a"] and list(gpc.EQ_4_10["b"]) == m410["b"]
    c = reduce(np.convolve, exp["design"]["c_factors"])
    ref = gpc.design(
        linear.force_integrator(np.array(m410["a"]), "ls"), np.array(m410["b"]), c, 1, 12, 1, exp["design"]["lam"]
    )
    np.testing.assert_array_equal(RST["Y"].r, ref.r)
    np.testing.assert_array_equal(RST["Y"].t, ref.t)
    np.testing.assert_allclose(RST["Y"].r, exp["r"], rtol=exp["tolerance_exact_integrator"])
    assert RST["Z"].params["lam"] == 0.001


@pytest.mark.parametrize("method", ["a", "b"])
def test_separable_equals_brute_force_on_the_rst_loop(machine, sp1ms, method):
    """ARCHITECTURE.md exactness, global case on the RST loop: OGA(a4) and OGA(b4)."""
    a = _run(machine, sp1ms, method)
    b = _run(machine, sp1ms, method, brute_force=True)
    assert a.schedule.equals(b.schedule)
    assert a.counts["evaluated_combinations"] == b.counts["evaluated_combinations"]
    # Not vacuous: K^global varies (on both axes for OGA(b4); OGA(a4) keeps Z at
    # 1 on this slice since the velocity-loop dead time of the Y/Z calibration).
    varies = [np.unique(a.schedule[f"kg_{x}"].to_numpy()).size > 2 for x in AXES]
    assert all(varies) if method == "b" else any(varies)


@pytest.mark.parametrize("method", ["a", "b"])
def test_schedules_stay_in_the_rst_range_and_resimulate(machine, sp1ms, method):
    """K^global in its admissible range (Ch.4 §3.2, Table 4.6's kind); the result's response
    is the RST loop (Fig 4.15) driven by the schedule; no K^P / K^F columns carry values."""
    r = _run(machine, sp1ms, method)
    assert r.config["controller"] == "gpc"
    for x in AXES:
        lo, hi = r.config["kglobal_ranges"][x]
        assert lo == 0.9 and hi >= 1.0  # K^global = 1 (f2a) is admissible by construction
        kg = r.schedule[f"kg_{x}"].to_numpy()
        assert kg.min() >= lo - 1e-12 and kg.max() <= hi + 1e-12
        assert np.all(np.isnan(r.schedule[f"kp_{x}"].to_numpy())) and np.all(np.isnan(r.schedule[f"kf_{x}"].to_numpy()))
    again = gpc.simulate_nonlinear(
        machine, sp1ms, RST, axes=AXES, kglobal={x: r.schedule[f"kg_{x}"].to_numpy() for x in AXES}
    )
    for x in AXES:
        np.testing.assert_array_equal(again[x].to_numpy(), r.response[x].to_numpy())


def test_bit_identical_on_one_and_two_threads(sp1ms, tmp_path):
    """Determinism of OGA(b4) on the RST loop with RAYON_NUM_THREADS = 1 and 2."""
    p = tmp_path / "sp.parquet"
    sp1ms.write_parquet(p)
    code = (
        "import oga_rs, polars as pl, hashlib; from oga_rs import search, gpc;"
        "m=oga_rs.Machine.mikron_ucp710();"
        f"sp=pl.read_parquet({str(p)!r});"
        "r=search.oga_b(m,sp,gains='global',tilt_deg=0.0,axes=('Y','Z'),rst=gpc.design_table_4_5(),"
        "config=search.OgaConfig(p0=3,t0=0.05,horizon=10,kglobal_min=0.9));"
        "print(hashlib.sha256(r.schedule.select('kg_Y','kg_Z').to_numpy().tobytes()).hexdigest())"
    )
    outs = set()
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        outs.add(
            subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
        )
    assert len(outs) == 1 and len(next(iter(outs)).strip()) == 64


def test_global_gain_range_follows_its_two_bounds(machine, sp1ms):
    """Ch.4 §3.2: the upper bound is the smaller of the (2.28) stability bound of the RST loop
    and the kinematic/current bound of the closed loop (relative rule against K^global = 1)."""
    ranges, table = gpc.global_gain_range(machine, sp1ms, RST, AXES, kglobal_min=0.9)
    for row in table.iter_rows(named=True):
        x = row["axis"]
        mg = gpc.max_global_gain(RST[x], RST[x].params["a"], RST[x].params["b"], 0.001)
        assert row["k_stability"] == mg.k_max
        assert ranges[x] == (0.9, min(row["k_stability"], row["k_kinematic"]))

    def worst(kg):
        u = utilisation(machine, gpc.simulate_nonlinear(machine, sp1ms, RST, axes=AXES, kglobal=kg), AXES)
        return {x: np.array([u[f"{x}_{k}_util"].max() for k in KINDS]) for x in AXES}

    base = worst(1.0)
    for row in table.iter_rows(named=True):
        x = row["axis"]
        if row["binding_kinematic"] is not None:
            over = worst(round(row["k_kinematic"] + 0.01, 12))[x]
            assert np.any(over > np.maximum(base[x], 1.0) * (1 + 1e-9))
        at = worst(row["k_kinematic"])[x]
        assert np.all(at <= np.maximum(base[x], 1.0) * (1 + 1e-9))


def test_rst_searches_refuse_other_gains_and_fixed_evaluates_f2a(machine, sp1ms):
    with pytest.raises(ValueError, match='only gains="global"'):
        search.oga_b(machine, sp1ms, gains="kf", axes=AXES, rst=RST)
    with pytest.raises(ValueError, match="no controller for axis"):
        search.oga_b(machine, sp1ms, gains="global", axes=AXES, rst={"Y": RST["Y"]})
    with pytest.raises(ValueError, match="no K\\^P or K\\^F"):
        search.fixed(machine, sp1ms, kp={"Y": 1.2}, axes=AXES, rst=RST)
    f2a = search.fixed(machine, sp1ms, tilt_deg=0.0, axes=AXES, rst=RST)
    direct = gpc.simulate_nonlinear(machine, sp1ms, RST, axes=AXES)
    for x in AXES:
        np.testing.assert_array_equal(f2a.response[x].to_numpy(), direct[x].to_numpy())
    assert f2a.config["controller"] == "gpc" and np.isfinite(f2a.mean_abs_um)
