"""The searches (Ch.2 §3.6, Ch.3): exactness of the separable evaluation, determinism,
admissible ranges, constraints, persistence and bad input."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import search

ROOT = Path(__file__).resolve().parents[1]
PART = ROOT / "fixtures" / "parts" / "thesis_like_yza.cl"

#: OGA(b) on the short setpoints can end worse than its initial gains (each decision is
#: never worse than holding over its horizon; the whole trajectory can be): the search says
#: so with WorseThanInitialWarning (tested in tests/test_search_scalable.py). The tests of
#: other properties below let that warning pass; any other warning is still an error.
ENDS_WORSE_OK = pytest.mark.filterwarnings("ignore::oga_rs.search.WorseThanInitialWarning")


@pytest.fixture(scope="module")
def short_setpoints(machine):
    """The first 40 blocks of the thesis-like part, planned at Te = 6 ms (a short trajectory)."""
    tp = oga_rs.read_toolpath(PART).head(40)
    sp = oga_rs.plan(machine, tp, feed=3.0)
    return sp.head(min(sp.height, 260))


@ENDS_WORSE_OK
def test_oga_b3_separable_equals_brute_force(machine, short_setpoints):
    """ARCHITECTURE.md: simulating each axis's candidates once and combining them gives
    exactly the schedule of simulating every combination (OGA(b3), p0 = 3)."""
    cfg = search.OgaConfig(p0=3, t0=0.05, horizon=6)
    a = search.oga_b(machine, short_setpoints, gains="both", config=cfg)
    b = search.oga_b(
        machine, short_setpoints, gains="both", config=search.OgaConfig(p0=3, t0=0.05, horizon=6, brute_force=True)
    )
    assert a.schedule.equals(b.schedule)
    assert a.counts["evaluated_combinations"] == b.counts["evaluated_combinations"]
    # Not vacuous: the schedule changes the gains somewhere.
    kf = a.schedule["kf_Y"].to_numpy()
    assert np.unique(np.round(np.concatenate([kf, a.schedule["kp_Z"].to_numpy()]), 12)).size > 2


def test_oga_a3_separable_equals_brute_force(machine, short_setpoints):
    """Same exactness for OGA(a3) (template (2.46)-(2.49), p0 = 3)."""
    a = search.oga_a(machine, short_setpoints, gains="both", config=search.OgaConfig(p0=3, t0=0.2))
    b = search.oga_a(machine, short_setpoints, gains="both", config=search.OgaConfig(p0=3, t0=0.2, brute_force=True))
    assert a.schedule.equals(b.schedule)
    assert a.counts["decisions"] == len(a.counts["horizon_starts"])


@ENDS_WORSE_OK
def test_schedules_stay_in_admissible_ranges(machine, short_setpoints):
    """(2.44): every scheduled gain lies in the Table 3.1 ranges; (4.4) for K^global."""
    r = search.oga_b(machine, short_setpoints, gains="both", config=search.OgaConfig(p0=5, t0=0.5, horizon=8))
    for a in ("Y", "Z", "A"):
        lo, hi = machine.kp_range(a)
        assert r.schedule[f"kp_{a}"].min() >= lo - 1e-12 and r.schedule[f"kp_{a}"].max() <= hi + 1e-12
        lo, hi = machine.kf_range(a)
        assert r.schedule[f"kf_{a}"].min() >= lo - 1e-12 and r.schedule[f"kf_{a}"].max() <= hi + 1e-12
    g = search.oga_b(machine, short_setpoints, gains="global", config=search.OgaConfig(p0=5, t0=0.5, horizon=8))
    # (4.4): K^global,max,Y = min(3.4/1.2, 1.08/0.9) = 1.2 with the Table 3.2 gains.
    assert g.schedule["kg_Y"].min() >= 0.5 - 1e-12 and g.schedule["kg_Y"].max() <= 1.2 + 1e-12


@ENDS_WORSE_OK
def test_fixed_axes_keep_their_gains(machine, short_setpoints):
    r = search.oga_b(
        machine, short_setpoints, gains="kf", fixed_axes=("Z",), config=search.OgaConfig(p0=5, t0=0.5, horizon=8)
    )
    assert r.schedule["kf_Z"].n_unique() == 1 and r.schedule["kf_Z"][0] == search.TABLE_3_2_KF["Z"]


def test_bit_identical_on_one_and_two_threads(short_setpoints, tmp_path):
    """Determinism: same schedule with RAYON_NUM_THREADS = 1 and 2."""
    sp_path = tmp_path / "sp.parquet"
    short_setpoints.write_parquet(sp_path)
    code = (
        "import oga_rs, polars as pl, hashlib; from oga_rs import search;"
        "m=oga_rs.Machine.mikron_ucp710();"
        f"sp=pl.read_parquet({str(sp_path)!r});"
        "r=search.oga_b(m,sp,gains='both',config=search.OgaConfig(p0=3,t0=0.05,horizon=6));"
        "print(hashlib.sha256(r.schedule.to_numpy().tobytes()).hexdigest())"
    )
    outs = set()
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        outs.add(
            subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
        )
    assert len(outs) == 1


# On the setpoints of the whole-program planner (rotary_path.rs) this OGA(b2) ends 22.8 % above its
# start (6.615 vs 5.389 µm); the test is about the counts, which hold either way.
@ENDS_WORSE_OK
def test_counts_report_decisions_candidates_and_hold_infeasible_instants(machine, short_setpoints):
    """OGA(b2) (2.59)-(2.61): one decision per instant, at most p0 candidates per axis and
    decision (W_a of (2.60), the hold candidate always among them), combinations = product of
    the admissible candidates, hold-infeasible instants (ARCHITECTURE.md rule) counted among the decisions."""
    r = search.oga_b(machine, short_setpoints, gains="kf", config=search.OgaConfig(p0=5, t0=0.1, horizon=8))
    c = r.counts
    n_axes = len(r.config["axes"])
    assert c["decisions"] == short_setpoints.height - 1
    assert c["decisions"] * n_axes <= c["simulated_candidates"] <= 5 * n_axes * c["decisions"]
    assert c["decisions"] <= c["evaluated_combinations"] <= 5**n_axes * c["decisions"]
    assert 0 <= c["infeasible_hold_instants"] <= c["decisions"]
    assert c["total_cost"] > 0.0 and np.isfinite(c["total_cost"]) and np.isfinite(r.mean_abs_um)
    # K^F really searched: more than the initial value appears on some axis.
    assert any(r.schedule[f"kf_{a}"].n_unique() > 1 for a in r.config["axes"])


@ENDS_WORSE_OK
def test_save_and_load_round_trip(machine, short_setpoints, tmp_path):
    r = search.oga_b(machine, short_setpoints, gains="kf", config=search.OgaConfig(p0=3, t0=0.1, horizon=6))
    p = r.save(tmp_path / "res")
    back = search.SearchResult.load(p)
    assert back.schedule.equals(r.schedule) and back.metrics["mean_abs_um"] == r.metrics["mean_abs_um"]
    with pytest.raises(FileExistsError):
        r.save(p)


def test_bad_configuration(machine, short_setpoints):
    with pytest.raises(ValueError, match="p0"):
        search.oga_b(machine, short_setpoints, config=search.OgaConfig(p0=1))
    with pytest.raises(ValueError, match="T0"):
        search.oga_b(machine, short_setpoints, config=search.OgaConfig(t0=1.5))
    with pytest.raises(ValueError, match="horizon"):
        search.oga_b(machine, short_setpoints, config=search.OgaConfig(horizon=10_000))
    with pytest.raises(ValueError, match="outside the admissible range"):
        search.oga_b(machine, short_setpoints, initial_kp={"Y": 9.0})
    with pytest.raises(ValueError, match="gains"):
        search.oga_b(machine, short_setpoints, gains="kq")
    with pytest.raises(ValueError, match="unknown axis"):
        search.oga_b(machine, short_setpoints, axes=("Y", "W"))
    fast = short_setpoints.with_columns((pl.col("Y") * 50.0).alias("Y"))
    with pytest.raises(ValueError, match="violate the"):
        search.oga_b(machine, fast)


def test_algorithm_1_gives_nine_horizons_on_the_thesis_like_part(machine):
    """Algorithm 1 with C0 = 0.02 mm^-1 on the reference C_C of the planned thesis-like part:
    nine horizons whose lengths match the Δs^h,k listed under Table 3.4
    (8.3126 ... 8.7577 mm) within 0.2 mm (the part was generated with those portions)."""
    sp = oga_rs.plan(machine, oga_rs.read_toolpath(PART), feed=3.0)
    ref = search._reference(machine, oga_rs.Setpoints.of(sp, machine.axes), oga_rs.Tool.ball(5.0), 5.0, 0.0, "exact")
    starts = search.horizon_starts(np.asarray(ref.contacts()["cc"]))
    assert len(starts) == 9
    s = sp["s"].to_numpy()
    lengths = np.diff(s[starts + [sp.height - 1]])
    thesis = [8.3126, 10.7076, 12.9685, 17.1182, 13.5307, 11.2934, 9.5413, 8.8023, 8.7577]
    np.testing.assert_allclose(lengths, thesis, atol=0.2)


def test_optimise_never_worse_than_warm_start_and_stays_in_range(machine, short_setpoints):
    """Issue 8 optimiser: the pattern search only accepts improving, admissible moves, so
    the result is never worse than its warm start; knot schedules stay in Table 3.1's ranges;
    the windowed re-simulation equals a straight re-simulation (checked inside `optimise`)."""
    warm = search.fixed(machine, short_setpoints)
    r = search.optimise(
        machine, short_setpoints, gains="both", warm_start=warm, knots=4, transition=5, max_evaluations=200
    )
    assert r.mean_abs_um <= warm.mean_abs_um + 1e-12
    assert r.counts["history_um"] == sorted(r.counts["history_um"], reverse=True)
    for a in ("Y", "Z", "A"):
        lo, hi = machine.kf_range(a)
        assert lo - 1e-12 <= r.schedule[f"kf_{a}"].min() and r.schedule[f"kf_{a}"].max() <= hi + 1e-12
        lo, hi = machine.kp_range(a)
        assert lo - 1e-12 <= r.schedule[f"kp_{a}"].min() and r.schedule[f"kp_{a}"].max() <= hi + 1e-12
    assert {row["gain"] for row in r.counts["knots"]} == {"kp", "kf"}


def test_optimise_default_stages_refine_the_knots_and_keep_the_warm_start_rule(machine, short_setpoints):
    """Issue 8 optimiser with its defaults (three knot layouts 100/200/400 capped at
    n / min_gap, screened trials re-checked exactly): every stage appears in the knot table
    with more knots than the one before, the result is never worse than the warm start,
    and the utilisation the result reports stays within max(1, the warm start's) per axis
    and constraint (the default rule, the warm start's worst over +-2 samples, implies it for the
    maxima); the reversal rule runs too."""
    warm = search.fixed(machine, short_setpoints)
    r = search.optimise(
        machine, short_setpoints, gains="both", warm_start=warm, knots=8, reversal_knots=0, max_evaluations=20000
    )
    assert r.mean_abs_um < warm.mean_abs_um
    per_stage = {st: sum(1 for row in r.counts["knots"] if row["stage"] == st) for st in (0, 1, 2)}
    assert 0 < per_stage[0] < per_stage[1] < per_stage[2], per_stage
    # stage 2 holds at most n / min_gap knots (+ reversal clusters) per gain and axis
    assert per_stage == {0: 6 * 8, 1: 6 * 16, 2: 6 * 32}, per_stage
    # screened trials: every undone move was a trial that passed the screen, so accepted
    # moves and undone ones together never exceed the trials evaluated
    assert r.config["screen"] == 1e-6
    assert r.counts["accepted"] > 0
    assert r.counts["accepted"] + r.counts["screen_undone"] <= r.counts["evaluations"], r.counts
    for col in ("v_util", "a_util", "j_util", "i_util", "di_util"):
        got = r.utilisation[col].to_numpy()
        ref = warm.utilisation[col].to_numpy()
        assert np.all(got <= np.maximum(ref, 1.0) * (1 + 1e-9)), (col, got, ref)
    rev = search.optimise(
        machine, short_setpoints, gains="both", warm_start=warm, rule="reversal", max_evaluations=2000
    )
    assert rev.mean_abs_um < warm.mean_abs_um


def test_optimise_bad_options_name_the_field_and_reversal_knots_are_dense(machine, short_setpoints):
    """Issue 8 optimiser: an unknown option string is a ValueError naming the option (no Rust
    panic crosses into Python); with ``reversal_knots`` the knot table holds, at each velocity
    reversal of an axis's setpoints, knots ``reversal_spacing`` samples apart."""
    for field, value in (
        ("rule", "bogus"),
        ("placement", "nowhere"),
        ("objective", "max"),
        ("stages", 0),
        ("screen", -1.0),
        ("expand", 0.5),
        ("early_min_step", -1e-3),
        ("stage_step", 0.0),
        ("stage_step", 1.5),
    ):
        with pytest.raises(ValueError, match=field):
            search.optimise(machine, short_setpoints, gains="kf", **{field: value}, max_evaluations=10)
    r = search.optimise(
        machine, short_setpoints, gains="kf", knots=2, reversal_knots=4, reversal_spacing=3, max_evaluations=50
    )
    a = "A"
    x = short_setpoints[a].to_numpy()
    d = np.diff(x)
    assert (d[1:] * d[:-1] < 0).any(), "the short part has an A reversal"
    samples = sorted(row["sample"] for row in r.counts["knots"] if row["axis"] == a and row["stage"] == 0)
    assert len(samples) > 2 and 3 in np.diff(samples)


def test_cancel_stops_a_running_search(machine):
    """Ctrl-C support: `_core.cancel()` makes a running search stop at its next decision
    and raise KeyboardInterrupt; the progress counter has advanced but not finished."""
    import threading
    import time

    from oga_rs import _core

    sp = oga_rs.plan(machine, oga_rs.read_toolpath(PART), feed=3.0)
    t0 = time.perf_counter()
    timer = threading.Timer(1.5, _core.cancel)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        search.oga_b(machine, sp, gains="both")
    timer.cancel()
    done, total = _core.progress()
    assert 0 < done < total
    assert time.perf_counter() - t0 < 10.0  # the full search takes ~15 s


@pytest.mark.parametrize("after_s", [2.0, 6.0])
def test_sigint_interrupts_the_cli_cleanly(tmp_path, after_s):
    """A real SIGINT to `oga demo` (after 2 s: in r0; after 6 s: in the OGA sweeps): exit
    code 1, no traceback, well before the demo would end. In the OGA sweeps this aborted the
    interpreter ("FATAL: exception not rethrown", SIGABRT): CPython 3.11's interrupted
    Thread.join let it shut down under the running core."""
    import signal
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "oga_rs.cli", "demo", "-o", str(tmp_path / "rep")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, (out, err)
    assert "Traceback" not in err and "interrupted" in out


def test_results_record_their_machine(machine, short_setpoints, tmp_path):
    """A saved result carries the machine it was computed with, so reports reuse it."""
    m2 = machine.with_values({"axes.Y.limits.j_max": 7.0})
    r = search.fixed(m2, short_setpoints)
    back = search.SearchResult.load(r.save(tmp_path / "res"))
    assert oga_rs.Machine.from_toml_text(back.config["machine_toml"]) == m2


def test_oga_a3_on_five_axes_names_the_combination_limit(machine):
    """OGA(a3) on the 5-axis part with the exhaustive product enumerates (candidates per
    axis)^5 ≈ 4e9 combinations at its first decision (Algorithm 1 with the separable
    evaluation, ARCHITECTURE.md): before the limit this aborted the process with a 64 GB
    allocation failure; now it is a ValueError that names the combination count and the
    ways out. (The default combination, "auto", runs it: tests/test_search_scalable.py.)"""
    from pathlib import Path

    part = Path(PART).parent / "freeform_5axis.cl"
    sp = oga_rs.plan(machine, oga_rs.read_toolpath(part), feed=3.0)
    with pytest.raises(ValueError, match=r"combinations .* exceed 20000000; tune fewer axes"):
        search.oga_a(
            machine, sp, gains="both", tilt_deg=12.0, config=search.OgaConfig(t0=0.1, combination="exhaustive")
        )
