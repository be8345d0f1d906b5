"""Searches on five moving axes (issue 18): the scalable combination step against the
exhaustive product of (2.59)-(2.61), best fixed gains (Ch.3 §1.3) on five axes, the T0 sweep
of Table 3.8, the comparison with the initial gains, moving-axis detection and bad input."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import search

ROOT = Path(__file__).resolve().parents[1]
PARTS = ROOT / "fixtures" / "parts"


@pytest.fixture(scope="module")
def five_axis_short(machine):
    """The first 120 setpoints of the 5-axis freeform part (X, Y, Z, A, C all move)."""
    sp = oga_rs.plan(machine, oga_rs.read_toolpath(PARTS / "freeform_5axis.cl").head(40), feed=3.0)
    sp = sp.head(min(sp.height, 120))
    assert search.moving_axes(sp) == ("X", "Y", "Z", "A", "C")
    return sp


@pytest.fixture(scope="module")
def three_axis_short(machine):
    tp = oga_rs.read_toolpath(PARTS / "thesis_like_yza.cl").head(40)
    sp = oga_rs.plan(machine, tp, feed=3.0)
    return sp.head(min(sp.height, 260))


def test_descent_never_worse_than_holding_and_its_gap_on_a_reduced_five_axis_problem(machine, five_axis_short):
    """OGA(b3) on five axes with p0 = 3 (9^5 = 59 049 combinations per decision: the
    exhaustive product is still affordable here). With ``gap_check`` every descent decision
    is compared with the exhaustive optimum of the horizon cost (2.23): the descent's cost
    is never above holding the gains and never below the exhaustive optimum (up to ties;
    otherwise one of the two is wrong); the gap report matches its table."""
    cfg = search.OgaConfig(p0=3, t0=0.05, horizon=6, combination="descent", gap_check=True)
    r = search.oga_b(machine, five_axis_short, gains="both", tilt_deg=12.0, config=cfg)
    c = r.counts
    assert c["descent_decisions"] == c["decisions"] == five_axis_short.height - 1 and c["exhaustive_decisions"] == 0
    assert c["combination_method"].startswith("block-coordinate descent")
    gap = c["gap"]
    assert gap["decisions"] == c["decisions"]
    assert gap["worse_than_hold"] == 0
    tie = 2 * search.TIE_ATOL_PER_POINT * 6  # the searches' tie tolerance on a 6-sample horizon, mm²
    for row in gap["table"]:
        assert row["chosen"] <= row["hold"] * (1 + 1e-9) + 1e-18, row
        # The exhaustive choice is the optimum up to ties (within which it prefers the smallest change).
        assert row["chosen"] >= row["exhaustive"] * (1 - 1e-9) - tie, row
    # The summary is the table's: gap in % of the exhaustive cost, ties counted as 0.
    pct = [
        0.0
        if r["chosen"] - r["exhaustive"] <= 1e-9 * r["exhaustive"] + tie
        else 100 * (r["chosen"] / r["exhaustive"] - 1)
        for r in gap["table"]
    ]
    assert gap["median_pct"] == pytest.approx(float(np.median(pct)), abs=1e-12)
    assert gap["max_pct"] == pytest.approx(max(pct), abs=1e-12)
    # A regression bound on this reduced problem (measured 1.14 % with the pair screen, 1.76 %
    # with every pair block exact; the target is 1 % on
    # the median decision, met with the thesis's horizon N = 25 at T0 = 0.1, not at T0 = 0.01:
    # benchmarks/results/optimise_freeform_5axis.md has the table).
    assert gap["median_pct"] <= 5.0, gap
    # Not vacuous: the descent moved away from holding at some decisions.
    assert sum(row["chosen"] < row["hold"] * (1 - 1e-6) for row in gap["table"]) > 0
    # Linear in the axes: far fewer combinations than the product.
    assert c["evaluated_combinations"] < c["decisions"] * 9**5 / 50


@pytest.mark.filterwarnings("ignore::oga_rs.search.WorseThanInitialWarning")
def test_auto_combination_is_the_exhaustive_product_on_three_axes(machine, three_axis_short):
    """Below ``exhaustive_limit`` the default ("auto") enumerates every combination: the
    schedule is bit for bit that of ``combination="exhaustive"`` (OGA(b3), p0 = 3). (These
    short setpoints end a little worse than the initial gains, +5.5 % at T0 = 0.05: the
    warning is not what this test checks.)"""
    base = dict(p0=3, t0=0.05, horizon=6)
    auto = search.oga_b(machine, three_axis_short, gains="both", config=search.OgaConfig(**base))
    exh = search.oga_b(
        machine, three_axis_short, gains="both", config=search.OgaConfig(**base, combination="exhaustive")
    )
    assert auto.schedule.equals(exh.schedule)
    assert auto.counts["exhaustive_decisions"] == auto.counts["decisions"] and auto.counts["descent_decisions"] == 0
    # And above it the descent takes over (limit 0), with fewer combinations evaluated.
    desc = search.oga_b(machine, three_axis_short, gains="both", config=search.OgaConfig(**base, exhaustive_limit=0))
    assert desc.counts["descent_decisions"] == desc.counts["decisions"]
    assert desc.counts["evaluated_combinations"] < auto.counts["evaluated_combinations"]


def test_oga_a3_runs_on_five_axes_and_exhaustive_still_names_the_limit(machine, five_axis_short):
    """OGA(a3) (template (2.46)-(2.49), p0 = 10) on five axes: (p0²)^5 = 10^10 combinations per
    decision. The default combination runs it (descent above the limit); the exhaustive
    product is refused with the combination count and the ways out."""
    r = search.oga_a(machine, five_axis_short, gains="both", tilt_deg=12.0, config=search.OgaConfig(t0=0.1))
    assert r.counts["descent_decisions"] == r.counts["decisions"] >= 1
    assert np.isfinite(r.mean_abs_um) and r.vs_initial is not None
    with pytest.raises(ValueError, match=r"combinations .* exceed 20000000; tune fewer axes"):
        search.oga_a(
            machine,
            five_axis_short,
            gains="both",
            tilt_deg=12.0,
            config=search.OgaConfig(t0=0.1, combination="exhaustive"),
        )


@pytest.mark.parametrize("dkp", [1.0, 0.5, 0.25])
def test_best_fixed_on_five_axes_against_the_exhaustive_grid(machine, five_axis_short, dkp):
    """r0 (Ch.3 §1.3) on five axes on a reduced grid (ΔK^F = 0.4; ΔK^P = 1: 3 x 3 points per
    axis, of which the relative rule admits 4, 9, 10, 1, 6 on these setpoints = 2160
    combinations; ΔK^P = 0.5: 21 120; ΔK^P = 0.25: 470 400): the descent path (coarse
    descent from three seeds and 32 spread starts, then the full grid from its end, from the
    best common-gains point and from 32 spread starts) against full enumeration; gap in % of
    mean |ε_C|. At ΔK^P = 1 the optimum is every axis at (K^P, K^F) = (2, 0.4), between
    coarse points: a descent from the coarse end alone stopped 55 % above it. At ΔK^P = 0.5
    the descents from the seeds alone end 3.01 % above the optimum (every move of 1-3 axes
    towards it is worse; 16 of the spread starts reach it, 8 do not)."""
    kw = dict(tilt_deg=12.0, dkp=dkp, dkf=0.4)
    exh = search.best_fixed(machine, five_axis_short, exhaustive_limit=10**9, **kw)
    desc = search.best_fixed(machine, five_axis_short, exhaustive_limit=0, coarse_limit=0, coarse=(2, 2), **kw)
    assert exh.counts["method"] == "exhaustive"
    assert desc.counts["method"] == (
        "coarse coordinate descent from 32 spread starts + coordinate descent from 32 spread starts"
    )
    # Where the product is large enough, the descent evaluates a fraction of it (on 2160
    # combinations the 65 starts cost more than enumerating them).
    if dkp == 0.5:
        assert desc.counts["evaluations"] < exh.counts["evaluations"] / 3
    if dkp == 0.25:
        assert exh.counts["evaluations"] > 400_000
        assert desc.counts["evaluations"] < exh.counts["evaluations"] / 20
    gap = desc.counts["core_metric_um"] / exh.counts["core_metric_um"] - 1.0
    assert gap >= -1e-9, "the exhaustive optimum must be the lowest"
    assert gap <= 0.01, f"gap {gap * 100:.2f} %"
    if dkp == 0.5:
        # Without the spread starts the seeds' descents stop 3.01 % above the optimum.
        seeds_only = search.best_fixed(
            machine, five_axis_short, exhaustive_limit=0, coarse_limit=0, coarse=(2, 2), starts=0, **kw
        )
        assert seeds_only.counts["method"] == "coarse coordinate descent + coordinate descent"
        assert seeds_only.counts["core_metric_um"] / exh.counts["core_metric_um"] - 1.0 > 0.02
    with pytest.raises(ValueError, match="starts"):
        search.best_fixed(machine, five_axis_short, starts=-1, **kw)


def test_t0_sweep_returns_the_best_of_table_3_8(machine, three_axis_short):
    """``t0="sweep"`` runs Rb1-Rb5 of Table 3.8 (T0 = 0.1, 0.05, 0.01, 0.001, 0.0001) and returns
    the one with the lowest mean |ε_C| (3.4); each row equals the search with that T0."""
    base = dict(p0=5, horizon=8)
    r = search.oga_b(machine, three_axis_short, gains="kf", config=search.OgaConfig(t0="sweep", **base))
    rows = r.counts["t0_sweep"]
    assert [row["t0"] for row in rows] == [0.1, 0.05, 0.01, 0.001, 0.0001]
    assert [row["case"] for row in rows] == ["Rb1", "Rb2", "Rb3", "Rb4", "Rb5"]
    best = min(rows, key=lambda row: row["mean_abs_um"])
    assert r.mean_abs_um == best["mean_abs_um"] and r.counts["t0"] == best["t0"] and best["chosen"]
    assert sum(row["chosen"] for row in rows) == 1
    assert len({round(row["mean_abs_um"], 9) for row in rows}) > 1, "the T0 values must differ in outcome"
    single = search.oga_b(machine, three_axis_short, gains="kf", config=search.OgaConfig(t0=rows[-1]["t0"], **base))
    assert single.mean_abs_um == rows[-1]["mean_abs_um"]
    with pytest.raises(ValueError, match="t0"):
        search.oga_b(machine, three_axis_short, gains="kf", config=search.OgaConfig(t0="swep"))
    a = search.oga_a(machine, three_axis_short, gains="kf", config=search.OgaConfig(t0="sweep"))
    assert [row["t0"] for row in a.counts["t0_sweep"]] == [1.0, 0.2, 0.1, 0.05, 0.01]


def _worse_case(machine, sp):
    """OGA(b2) with a one-sample horizon and T0 = 1 (2.55): each decision is greedy over the
    next sample only and K^F jumps by a quarter of its range; on this part it ends about
    seven times worse than Table 3.2's gains (the thesis's Rb1-like sensitivity to T0)."""
    return dict(gains="kf", config=search.OgaConfig(p0=5, t0=1.0, horizon=1))


def test_ending_worse_than_the_initial_gains_warns_and_fallback_returns_them(machine, three_axis_short):
    """Every result carries ``vs_initial`` (mean |ε_C| (3.4) against the simulated initial
    gains). A search that ends worse warns with both numbers; ``fallback=True`` returns the
    initial schedule, flagged in ``counts``."""
    kw = _worse_case(machine, three_axis_short)
    initial = search.fixed(machine, three_axis_short)
    with pytest.warns(search.WorseThanInitialWarning, match=r"worse than its initial gains") as rec:
        r = search.oga_b(machine, three_axis_short, **kw)
    assert f"{initial.mean_abs_um:.4f}" in str(rec[0].message) and f"{r.mean_abs_um:.4f}" in str(rec[0].message)
    assert 'try another T0 (t0="sweep")' in str(rec[0].message)  # one T0: the sweep is the way out
    assert r.counts["initial_mean_abs_um"] == pytest.approx(initial.mean_abs_um, rel=1e-12)
    assert r.vs_initial == pytest.approx(r.mean_abs_um / initial.mean_abs_um - 1.0, rel=1e-12) and r.vs_initial > 0
    assert r.counts["fallback"] is False
    cfg = kw["config"]
    with pytest.warns(search.WorseThanInitialWarning, match="fallback=True"):
        fb = search.oga_b(
            machine, three_axis_short, gains=kw["gains"], config=search.OgaConfig(**{**cfg.__dict__, "fallback": True})
        )
    assert fb.counts["fallback"] is True and fb.counts["searched_mean_abs_um"] == r.mean_abs_um
    assert fb.mean_abs_um == initial.mean_abs_um
    assert fb.schedule["kf_Y"].n_unique() == 1 and fb.schedule["kf_Y"][0] == search.TABLE_3_2_KF["Y"]
    # A search that improves does not warn and reports a negative vs_initial.
    with warnings.catch_warnings():
        warnings.simplefilter("error", search.WorseThanInitialWarning)
        good = search.oga_b(machine, three_axis_short, gains="kf", config=search.OgaConfig(p0=5, t0=0.001, horizon=8))
    assert good.vs_initial < 0 and good.counts["fallback"] is False


def test_the_cli_table_shows_a_worse_result_in_red():
    """The CLI results table marks a search that ended worse than its initial gains in red."""
    from oga_rs import cli

    assert cli._vs_initial_cell(0.25) == "[red]+25.0 % worse[/red]"
    assert cli._vs_initial_cell(-0.5) == "-50.0 %"
    assert cli._vs_initial_cell(None) == "-"


def test_an_axis_that_does_not_move_is_not_searched(machine, five_axis_short):
    """A constant A of 25° stored with rounding noise (1e-9 deg) does not move: the default
    axis set leaves it out (span <= 1e-6 mm or deg), so a 5-axis part with a fixed tilt is a
    4-axis problem."""
    n = five_axis_short.height
    noise = 1e-9 * np.sin(np.arange(n))
    sp = five_axis_short.with_columns(pl.Series("A", 25.0 + noise))
    assert search.moving_axes(sp) == ("X", "Y", "Z", "C")
    r = search.oga_b(machine, sp, gains="kf", tilt_deg=12.0, config=search.OgaConfig(p0=3, t0=0.01, horizon=4))
    assert r.config["axes"] == ["X", "Y", "Z", "C"]
    assert "kf_A" not in r.schedule.columns


def test_empty_axes_are_named(machine, three_axis_short):
    with pytest.raises(ValueError, match="`axes` is empty"):
        search.oga_b(machine, three_axis_short, axes=())
    with pytest.raises(ValueError, match="`axes` is empty"):
        search.best_fixed(machine, three_axis_short, axes=[])
    still = three_axis_short.with_columns(*(pl.lit(1.0).alias(a) for a in oga_rs.AXES))
    with pytest.raises(ValueError, match="no axis moves"):
        search.oga_a(machine, still)
    with pytest.raises(ValueError, match="combination"):
        search.oga_b(machine, three_axis_short, config=search.OgaConfig(combination="greedy"))


def test_screened_pairs_evaluate_fewer_combinations_and_never_end_above_holding(machine, five_axis_short):
    """OGA(b3) (2.59)-(2.61) on five axes, p0 = 3: the descent's pair phase rated by the
    linearised estimate (``pair_screen`` = 32 best-rated moves evaluated exactly) against every
    pair block evaluated exactly (``pair_screen=0``); both never above holding (gap_check rows)."""
    base = dict(p0=3, t0=0.05, horizon=6, combination="descent", gap_check=True)
    rows = {}
    for ps in (0, 32):
        r = search.oga_b(
            machine, five_axis_short, gains="both", tilt_deg=12.0, config=search.OgaConfig(pair_screen=ps, **base)
        )
        assert all(row["chosen"] <= row["hold"] * (1 + 1e-9) + 1e-18 for row in r.counts["gap"]["table"])
        rows[ps] = r.counts
    assert "linearised screen" in rows[32]["combination_method"]
    assert "linearised screen" not in rows[0]["combination_method"]
    # 10 pairs x 81 moves per exact pair phase against about 45 + 32 screened ones.
    assert rows[32]["evaluated_combinations"] < rows[0]["evaluated_combinations"] / 3
    with pytest.raises(ValueError, match="pair_screen"):
        search.oga_b(machine, five_axis_short, gains="both", config=search.OgaConfig(pair_screen=-1, **base))


def test_five_axis_searches_are_bit_identical_on_one_and_two_threads(five_axis_short, tmp_path):
    """Determinism of the scalable paths (screened descent of OGA(b3), r0's spread starts):
    the same schedules with RAYON_NUM_THREADS = 1 and 2."""
    sp_path = tmp_path / "sp.parquet"
    five_axis_short.write_parquet(sp_path)
    code = (
        "import oga_rs, polars as pl, hashlib; from oga_rs import search;"
        "m=oga_rs.Machine.mikron_ucp710();"
        f"sp=pl.read_parquet({str(sp_path)!r});"
        "a=search.oga_b(m,sp,gains='both',tilt_deg=12.0,config=search.OgaConfig(p0=3,t0=0.05,horizon=6,combination='descent'));"
        "b=search.best_fixed(m,sp,tilt_deg=12.0,dkp=0.5,dkf=0.4,exhaustive_limit=0,coarse_limit=0,coarse=(2,2));"
        "print(hashlib.sha256(a.schedule.to_numpy().tobytes()+b.schedule.to_numpy().tobytes()).hexdigest())"
    )
    outs = set()
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        outs.add(
            subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
        )
    assert len(outs) == 1
