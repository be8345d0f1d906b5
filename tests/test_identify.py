"""`oga identify` / `oga_rs.identification.fit_axis`: a drive identified from measured traces.

The "measured" traces are simulated from the bundled Mikron machine (whose Y
drive is calibrated to the thesis's identified model (3.1) and K^P,max = 3.4
of Table 3.1) with the noise model of `oga_rs.synthetic_traces` (encoder
quantisation, velocity and current noise at level p, seeded), and the fit
starts from a deliberately wrong base machine (velocity PI, current PI, dead
time and friction all off by 30-70 %), so recovering the truth is the fitter's
work, not its start.

Tolerances. At p = 0 the traces are the model's own output: recovery must be
exact to rounding (1e-6 relative). At p = 1 % a least-squares fit cannot do
better than the noise allows; its own linearised covariance (residual
variance and Jacobian at the optimum) gives the standard error σ of each
parameter. The test accepts |error| ≤ 4σ (a 6e-5 chance per parameter of a
false failure under the model) and requires σ itself to be small (velocity
PI < 0.5 %, current PI < 1 %, friction a < 1 %, b, c < 3 %, d < 8 % at 1 %
noise, the values the experiment design of `synthetic_traces` reaches), so a
test cannot pass by reporting a large uncertainty. K^P,max (2.39) on the
conditions of (3.3) must come out as Table 3.1's 3.4.
"""

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import oga_rs
from oga_rs import data
from oga_rs.cli import main
from oga_rs.identification import fit_axis, identify_axis
from oga_rs.identification_report import fit_summary, write_fit_report, write_machine_file
from oga_rs.machine_text import replace_values
from oga_rs.synthetic_traces import measured_traces
from oga_rs.traces import parse_header, read_trace

TRUTH = oga_rs.Machine.mikron_ucp710()
#: A base machine wrong in every value the fit identifies (friction: Z's Table A.1 row).
WRONG = TRUTH.with_values(
    {
        "axes.Y.velocity_pi.kp": 0.5,
        "axes.Y.velocity_pi.ti": 0.009,
        "axes.Y.current_pi.kp": 7.0,
        "axes.Y.velocity_pi.feedback_delay": 0.0,
        "axes.Y.friction.a": 1.42,
        "axes.Y.friction.b": 0.0165,
        "axes.Y.friction.c": -0.6301,
        "axes.Y.friction.d": -0.2625,
        "axes.Y.friction.i0": 0.79,
    }
)
Y = TRUTH.axis("Y")
LOOP_TRUE = (Y["velocity_pi"]["kp"], Y["velocity_pi"]["ti"], Y["current_pi"]["kp"])
FRICTION_TRUE = tuple(Y["friction"][k] for k in "abcd")


@pytest.fixture(scope="module")
def noisy():
    return measured_traces(TRUTH, "Y", noise=0.01, seed=1)


@pytest.fixture(scope="module")
def noisy_fit(noisy):
    return fit_axis(
        noisy["steps"], noisy["sweep"], noisy["validation"], machine=WRONG, axis="Y", kp=noisy["kp"], kf=noisy["kf"]
    )


def _loop(fit):
    return (fit.loop.kp, fit.loop.ti, fit.loop.current_kp)


def test_exact_traces_recover_the_drive_exactly():
    tr = measured_traces(TRUTH, "Y", noise=0.0)
    fit = fit_axis(tr["steps"], tr["sweep"], machine=WRONG, axis="Y")
    np.testing.assert_allclose(_loop(fit), LOOP_TRUE, rtol=1e-6)
    assert fit.loop.feedback_delay == pytest.approx(Y["velocity_pi"]["feedback_delay"], abs=1e-12)
    f = fit.friction
    np.testing.assert_allclose((f.a, f.b, f.c, f.d), FRICTION_TRUE, rtol=1e-5)
    assert f.i0 == pytest.approx(Y["friction"]["i0"], abs=2e-4)  # Table A.1: i0 = a + c to its printed digits
    assert abs(f.gravity_current) < 1e-6
    assert max(fit.loop.velocity_rms) < 1e-6


def test_noisy_traces_recover_the_drive_within_their_standard_errors(noisy_fit):
    fit = noisy_fit
    assert fit.loop.feedback_delay == pytest.approx(Y["velocity_pi"]["feedback_delay"], abs=1e-12)
    rel = (np.array(_loop(fit)) - LOOP_TRUE) / LOOP_TRUE
    std = np.array(fit.loop.relative_std)
    assert np.all(std < [0.005, 0.005, 0.01]), std
    assert np.all(np.abs(rel) <= 4 * std), (rel, std)
    f = fit.friction
    est = np.array([f.a, f.b, f.c, f.d])
    fstd = np.array(f.std[:4])
    assert np.all(fstd / np.abs(FRICTION_TRUE) < [0.01, 0.03, 0.03, 0.08]), fstd / np.abs(FRICTION_TRUE)
    assert np.all(np.abs(est - FRICTION_TRUE) <= 4 * fstd), (est, fstd)
    assert abs(f.gravity_current) <= 4 * f.std[4]
    # The residual is the noise: about 1 % of the step, not more.
    assert all(0.005 < r < 0.02 for r in fit.loop.velocity_rms)


def test_identified_y_axis_gives_table_3_1_kp_max(noisy_fit):
    """(2.39) with GM >= 15 dB, PM >= 70 deg on the identified (3.3): K^P,max = 3.4 (Table 3.1)."""
    expected = json.loads((Path(__file__).parents[1] / "fixtures/expected/identified_models.json").read_text())
    assert noisy_fit.kp_max.k_max == pytest.approx(3.4)
    assert noisy_fit.kp_max.k_exact == pytest.approx(expected["axes"]["Y"]["kp_exact"], abs=0.01)
    assert noisy_fit.kp_range == pytest.approx((0.9, 3.4))
    again = identify_axis(noisy_fit.machine, "Y").kp_max
    assert again.k_exact == noisy_fit.kp_max.k_exact


def test_position_loop_validation_follows_the_measurement(noisy_fit):
    """Fig 2.3: the identified model's tracking error against the measured one."""
    v = noisy_fit.validation
    assert v.rms_measured > 5.0  # µm: the trace really tracks with an error
    assert v.rms_diff < 0.01 * v.rms_measured
    assert v.rms_diff < 0.5 * v.rms_diff_base  # the wrong base model is measurably worse


def test_written_machine_file_loads_and_gives_the_same_kp_max(noisy_fit, tmp_path):
    out = write_machine_file(noisy_fit, tmp_path / "y.toml")
    m = oga_rs.Machine.from_toml(out)
    assert m == noisy_fit.machine
    assert identify_axis(m, "Y").kp_max.k_exact == noisy_fit.kp_max.k_exact
    text = out.read_text()
    assert "identified by oga identify from step 0, step 1, step 2, step 3" in text
    assert "identified as a + c" in text
    with pytest.raises(FileExistsError, match="exists"):
        write_machine_file(noisy_fit, out)
    assert out.read_text() == text
    out.write_text("older")
    assert write_machine_file(noisy_fit, out, force=True).read_text() == text
    page = write_fit_report(noisy_fit, tmp_path / "y.html")
    body = page.read_text()
    assert body.count("<img") == 4  # steps, dead time, sweep, validation
    assert "K<sup>P,max</sup>" in body
    with pytest.raises(FileExistsError):
        write_fit_report(noisy_fit, page)
    s = fit_summary(noisy_fit)
    assert s["kp_max"] == pytest.approx(3.4)
    assert s["values"]["axes.Y.velocity_pi.kp"] == noisy_fit.loop.kp


def test_cli_identify_writes_a_machine_that_reloads(tmp_path, capsys):
    folder = tmp_path / "traces"
    assert main(["identify", "--axis", "Y", "--example-traces", str(folder), "--noise", "0.01", "--json"]) == 0
    meta = json.loads(capsys.readouterr().out)
    steps = [a for f in sorted(meta["files"]) if f.startswith("step_") for a in ("--step", str(folder / f))]
    args = [
        "identify",
        "--axis",
        "Y",
        *steps,
        "--sweep",
        str(folder / "sweep.csv"),
        "--validate",
        str(folder / "position_loop.csv"),
        "--kp",
        str(meta["kp"]),
        "--kf",
        str(meta["kf"]),
        "--delays",
        "6-10",
        "-o",
        str(tmp_path / "y.toml"),
        "--json",
    ]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    m = oga_rs.Machine.from_toml(out["output"])
    assert identify_axis(m, "Y").kp_max.k_max == pytest.approx(out["kp_max"]) == pytest.approx(3.4)
    assert m.axis("Y")["velocity_pi"]["kp"] == out["values"]["axes.Y.velocity_pi.kp"]
    text = Path(out["output"]).read_text()
    assert "Table A.1" in text  # the base file's comments are kept
    assert "identified by oga identify from step_0.csv" in text
    page = Path(out["report"]).read_bytes()
    # Never overwritten without --force: usage error, both files unchanged.
    assert main(args) == 2
    assert "exists" in capsys.readouterr().out
    assert Path(out["output"]).read_text() == text and Path(out["report"]).read_bytes() == page


# ------------------------------------------------------------------ bad input


@pytest.fixture(scope="module")
def exact():
    return measured_traces(TRUTH, "Y", noise=0.0)


def _fit_steps(steps, **kw):
    return fit_axis(steps, machine=TRUTH, axis="Y", delays=[8], **kw)


def test_missing_column_is_named(exact):
    step = exact["steps"][0].drop("velocity[m/min]")
    with pytest.raises(ValueError, match=r"step 0: lacks column `velocity`"):
        _fit_steps([step])


def test_non_monotonic_time_names_the_row(exact):
    t = exact["steps"][0]["t[s]"].to_numpy().copy()
    t[50], t[51] = t[51], t[50]
    step = exact["steps"][0].with_columns(pl.Series("t[s]", t))
    with pytest.raises(ValueError, match=r"column `t\[s\]` at row 51: time is not increasing"):
        _fit_steps([step])


def test_nan_names_column_and_csv_line(exact, tmp_path):
    v = exact["steps"][0]["velocity[m/min]"].to_numpy().copy()
    v[30] = np.nan
    path = tmp_path / "nan.csv"
    exact["steps"][0].with_columns(pl.Series("velocity[m/min]", v)).write_csv(path)
    with pytest.raises(ValueError, match=r"nan.csv: column `velocity\[m/min\]` at row 30 \(line 32\)"):
        _fit_steps([path])


def test_saturated_step_is_refused(exact):
    from oga_rs.synthetic_traces import _noisy, step_command

    tv = TRUTH.data["machine"]["velocity_loop_period"]
    big = _noisy(TRUTH, "Y", 2 * tv, step_command(25.0, 2 * tv), 0.0, np.random.default_rng(0))
    # The measured current lags its clamped reference (52 A against 60 A): the
    # fitted model shows where the reference met f(V_m)/K_t.
    assert big["current[A]"].abs().max() < 0.98 * 60.0
    with pytest.raises(ValueError, match=r"step 0: row \d+: the fitted model's current reference reaches"):
        _fit_steps([big])
    at_limit = big.with_columns(pl.col("current[A]") * (59.5 / big["current[A]"].abs().max()))
    with pytest.raises(ValueError, match=r"column `current` at row \d+: .* at the current limit"):
        _fit_steps([at_limit])


def test_too_short_record_is_refused(exact):
    with pytest.raises(ValueError, match=r"too short: 5 samples after the command change at row 8"):
        _fit_steps([exact["steps"][0].head(13)])
    with pytest.raises(ValueError, match=r"too short"):
        _fit_steps([exact["steps"][0].head(6)])


def test_record_not_at_rest_is_refused(exact):
    step = exact["steps"][0].with_columns(pl.col("command[m/min]") + 1.0)
    with pytest.raises(ValueError, match=r"column `command` at row 0: a step record must start at rest"):
        _fit_steps([step])


def test_unknown_unit_and_one_direction_sweep(exact):
    step = exact["steps"][0].rename({"velocity[m/min]": "velocity[furlong/s]"})
    with pytest.raises(ValueError, match=r"column `velocity` has unit 'furlong/s'"):
        _fit_steps([step])
    forward = exact["sweep"].with_columns(pl.col(c).abs() for c in ("command[m/min]", "velocity[m/min]", "current[A]"))
    with pytest.raises(ValueError, match=r"sweep: .*each direction, got 20 positive and 0 negative"):
        fit_axis(exact["steps"], forward, machine=TRUTH, axis="Y", delays=[8])


def test_validation_needs_its_gains_and_a_velocity_loop_multiple(exact):
    with pytest.raises(ValueError, match="needs the K\\^P and K\\^F"):
        fit_axis(exact["steps"][:1], validation=exact["validation"], machine=TRUTH, axis="Y", delays=[8])
    step = exact["steps"][0].with_columns(pl.col("t[s]") * 1.1)
    with pytest.raises(ValueError, match="not a multiple of the velocity-loop period"):
        _fit_steps([step])


def test_units_in_headers_and_flags_convert():
    """mm/s and ms in the header, or given as units=, read as m/min and s."""
    df = pl.DataFrame(
        {"time (ms)": np.arange(12) * 0.25, "command": np.r_[0.0, [100.0] * 11], "velocity[mm/s]": np.zeros(12)}
    )
    tr = read_trace(df, ("t", "command", "velocity"), columns={"t": "time"}, units={"command": "mm/s"})
    assert tr.te == pytest.approx(0.25e-3)
    assert tr.columns["command"][1] == pytest.approx(6.0)  # 100 mm/s = 6 m/min
    assert parse_header("velocity [m/min]") == ("velocity", "m/min")
    with pytest.raises(ValueError, match="says unit 'mm/s' but 'm/min' was given"):
        read_trace(df, ("t", "command", "velocity"), columns={"t": "time"}, units={"velocity": "m/min"})


def test_machine_text_keeps_comments_and_replaces_arrays():
    text = data.machine_path("mikron_ucp710").read_text()
    edited = replace_values(
        TRUTH._core.to_toml_str(), {"axes.Y.gains.kp_range": [0.9, 3.3], "axes.Y.velocity_pi.kp": 0.7}, {}
    )
    m = oga_rs.Machine.from_toml_text(edited)
    assert m.kp_range("Y") == (0.9, 3.3) and m.axis("Y")["velocity_pi"]["kp"] == 0.7
    edited = replace_values(text, {"axes.Z.velocity_pi.ti": 0.0091}, {"axes.Z.velocity_pi.ti": "a note"})
    assert "ti = 0.0091  # a note" in edited
    assert edited.count("#") == text.count("#")
    assert oga_rs.Machine.from_toml_text(edited).axis("Z")["velocity_pi"]["ti"] == 0.0091


def test_kf_range_from_a_reference_trajectory():
    """K^F,max (2.43) of the identified Z on the thesis-like part equals the file's machine's there."""
    from oga_rs.constraints import kf_max

    sp = oga_rs.plan(TRUTH, oga_rs.read_toolpath(data.part_path("thesis_like_yza")), feed=3.0)
    tr = measured_traces(TRUTH, "Z", noise=0.0)
    fit = fit_axis(tr["steps"], tr["sweep"], machine=TRUTH, axis="Z", delays=[8], kf_setpoints=sp)
    truth_kf, table = kf_max(TRUTH, sp, "Z")
    assert not table["binding"].is_null().all()  # a constraint binds: the value means something
    assert fit.kf_identified and fit.kf_range == pytest.approx((0.0, truth_kf), abs=0.011)
    assert "K^F,max (2.43)" in fit.notes["axes.Z.gains.kf_range"]
    with pytest.raises(ValueError, match="lacks column `Z`"):
        fit_axis(tr["steps"][:1], machine=TRUTH, axis="Z", delays=[8], kf_setpoints=sp.drop("Z"))


def test_parquet_trace_and_cli_bad_input(exact, tmp_path, capsys):
    """A Parquet record reads as its table; a bad CSV through `oga identify` names the column and line (exit 1)."""
    pq = tmp_path / "step.parquet"
    exact["steps"][2].write_parquet(pq)
    from_file = _fit_steps([pq])
    from_frame = _fit_steps([exact["steps"][2]])
    assert _loop(from_file) == _loop(from_frame)
    assert from_file.sources["steps"] == ["step.parquet"]
    bad = tmp_path / "bad.csv"
    exact["steps"][0].drop("command[m/min]").write_csv(bad)
    assert main(["identify", "--axis", "Y", "--step", str(bad), "-o", str(tmp_path / "m.toml")]) == 1
    assert "bad.csv: lacks column `command`" in capsys.readouterr().out
    assert not (tmp_path / "m.toml").exists()


def test_b_axis_of_a_bc_trunnion_is_identified():
    # The B/C trunnion's B drive is the Mikron's A drive (generic_bc_trunnion.toml):
    # the same traces give the same fit, bit for bit, on B as on the Mikron's A,
    # close to the truth (a rotary drive's exact traces: within 3e-5 relative,
    # where the LM stops; Y's reach 1e-6), and the validation runs on B.
    fits = {}
    for m, ax in ((TRUTH, "A"), (oga_rs.Machine.bundled("generic_bc_trunnion"), "B")):
        d = m.axis(ax)
        wrong = m.with_values({f"axes.{ax}.velocity_pi.kp": 0.8 * d["velocity_pi"]["kp"], f"axes.{ax}.friction.a": 1.5})
        tr = measured_traces(m, ax, noise=0.0)
        fits[ax] = fit_axis(
            tr["steps"], tr["sweep"], tr["validation"], machine=wrong, axis=ax, kp=tr["kp"], kf=tr["kf"]
        )
        truth = (d["velocity_pi"]["kp"], d["velocity_pi"]["ti"], d["current_pi"]["kp"])
        np.testing.assert_allclose(_loop(fits[ax]), truth, rtol=1e-4)
        assert fits[ax].validation is not None
    assert _loop(fits["B"]) == _loop(fits["A"])
    assert [getattr(fits["B"].friction, k) for k in ("a", "b", "c", "d", "i0")] == [
        getattr(fits["A"].friction, k) for k in ("a", "b", "c", "d", "i0")
    ]
    with pytest.raises(ValueError, match="expected one of X, Y, Z, B, C"):
        fit_axis(tr["steps"], machine=oga_rs.Machine.bundled("generic_bc_trunnion"), axis="A")
