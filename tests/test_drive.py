"""Nonlinear axis drive: calibration to (3.1)/(4.10), the P+FFW steady state, bad input."""

import numpy as np
import polars as pl
import pytest

import oga_rs
import oga_rs.cli

TE = 0.006


def ramp_setpoints(n=500, v=50.0, hold=5, te=TE):
    t = np.arange(n) * te
    y = np.where(np.arange(n) < hold, 0.0, (np.arange(n) - hold) * te * v)
    z = np.zeros(n)
    return pl.DataFrame({"t": t, "X": z, "Y": y, "Z": z, "A": z, "C": z})


def test_y_step_matches_3_1_within_2_percent(machine, calibration_module):
    """(3.1): 15 m/min velocity step (half V^max, Ch.3 §1.2) at 6 ms on the thesis's model
    (friction on, no current clamp: Ch.2 §1); RMS error over 0-0.18 s below 2 % of the
    final value."""
    cal = calibration_module
    sim = oga_rs.velocity_step_response(machine, "Y", 15.0, 0.006, 0.18, saturate_current=False) / 15.0
    ref = cal.reference_3_1(sim.size)
    rms = float(np.sqrt(np.mean((sim - ref) ** 2)))
    assert sim.size == 31
    assert rms < 0.02, rms
    # The identified response overshoots to ~1.26 (DIGEST); the model must overshoot too.
    assert 1.1 < sim.max() < 1.35


def test_y_step_against_4_10_within_4_percent(machine, calibration_module):
    """Velocity part of (4.10) at 1 ms (settles at 0.981): RMS within 4 % for the calibrated
    model (friction on, no current clamp, as for (3.1))."""
    cal = calibration_module
    sim = oga_rs.velocity_step_response(machine, "Y", 15.0, 0.001, 0.18, saturate_current=False) / 15.0
    ref = cal.reference_4_10_velocity(sim.size)
    assert abs(ref[-1] - 0.981) < 0.002
    rms = float(np.sqrt(np.mean((sim - ref) ** 2)))
    assert rms < 0.04, rms


def test_calibration_script_reproduces_machine_values(machine, calibration_module, tmp_path, monkeypatch):
    """The calibration (J over (3.1), (4.10) and K^P,max = 3.4 of Table 3.1) re-derives the Y
    parameters of the machine file within 2 %, keeps the file's 1 ms speed-feedback dead time
    over none, and without a dead time misses the step tolerances."""
    cal = calibration_module
    monkeypatch.setattr(cal, "REPORT", tmp_path / "report.md")
    steps = round(machine.axis("Y")["velocity_pi"]["feedback_delay"] / machine.data["machine"]["velocity_loop_period"])
    assert steps == 8
    assert cal.main(["--delay-steps", f"0,{steps}"]) == 0
    text = (tmp_path / "report.md").read_text()
    for path in cal.PARAMS:
        key = path.split(".")
        file_value = machine.axis("Y")[key[2]][key[3]]
        fitted = float(text.split(f"`{path}` | ")[1].split(" ")[0])
        assert fitted == pytest.approx(file_value, rel=0.02)
    assert float(text.split(f"`{cal.DELAY}` | ")[1].split(" ")[0]) == pytest.approx(0.001)
    scan = [
        [c.strip() for c in r.split("|")[1:-1]] for r in text.splitlines() if r.startswith("| ") and r.count("|") == 11
    ]
    rows = {int(c[0]): c for c in scan if c[0].isdigit()}
    assert sorted(rows) == [0, steps]
    rms31, rms410, kmax = (float(rows[0][5]), float(rows[0][6]), float(rows[0][7]))
    assert kmax == 3.4 and (rms31 > 0.02 or rms410 > 0.04), rows[0]
    assert float(rows[steps][5]) <= 0.02 and float(rows[steps][6]) <= 0.04 and float(rows[steps][7]) == 3.4
    assert "met." in text and "NOT met" not in text


def test_current_clamp_engages_in_the_identification_step(machine):
    """Why the §1.2 experiment runs without the clamp: the calibrated Y step drives the current
    reference past f(V_m)/K_t (2.36) for a moment; with the clamp the step is slower."""
    free = oga_rs.velocity_step_response(machine, "Y", 15.0, 0.006, 0.18, saturate_current=False)
    clamped = oga_rs.velocity_step_response(machine, "Y", 15.0, 0.006, 0.18)
    assert clamped[1] < free[1] - 0.05 * 15.0
    assert abs(clamped[-1] - free[-1]) < 1e-3 * 15.0


@pytest.mark.parametrize("axis,kp,kf", [("Y", 1.2, 0.9), ("Z", 1.8, 0.8), ("A", 1.0, 0.9)])
def test_ramp_steady_state_error_matches_p_ffw_formula(machine, axis, kp, kf):
    """Best fixed gains of Table 3.2, friction off: steady error of a ramp is (1 - K^F) v / K^P
    (K^P x 1000/60 in 1/s), within 1 %."""
    v = 50.0 if axis != "A" else 30.0
    sp = ramp_setpoints(v=v).rename({"Y": "tmp"}).with_columns(pl.col("tmp").alias(axis))
    if axis != "Y":
        sp = sp.with_columns(pl.lit(0.0).alias("Y"))
    sp = sp.drop("tmp").select("t", "X", "Y", "Z", "A", "C")
    r = oga_rs.simulate(machine, sp, kp={axis: kp}, kf={axis: kf}, axes=(axis,), friction=False)
    e = r[f"{axis}_err"][-1]
    expected = (1 - kf) * v / (kp * 1000 / 60)
    assert e == pytest.approx(expected, rel=0.01)


def test_friction_causes_jerk_spikes_at_start(machine):
    """DIGEST: with Table A.1 friction the (2.30) jerk exceeds J^max around stick-slip;
    without friction the same motion stays smooth."""
    sp = pl.read_parquet(oga_rs.cli.DEMO_SETPOINTS)
    with_f = oga_rs.simulate(machine, sp, kp={"Y": 1.2}, kf={"Y": 0.9}, axes=("Y",))
    without = oga_rs.simulate(machine, sp, kp={"Y": 1.2}, kf={"Y": 0.9}, axes=("Y",), friction=False)
    j_max = machine.limits_internal("Y")[2]
    assert np.abs(with_f["Y_jerk"].to_numpy()).max() > j_max
    assert np.abs(without["Y_jerk"].to_numpy()).max() < j_max


def test_per_sample_schedule_equals_constant(machine):
    sp = ramp_setpoints(n=200)
    a = oga_rs.simulate(machine, sp, kp={"Y": 1.3}, kf={"Y": 0.8}, axes=("Y",))
    b = oga_rs.simulate(machine, sp, kp={"Y": np.full(200, 1.3)}, kf={"Y": np.full(200, 0.8)}, axes=("Y",))
    assert a.equals(b)


def test_schedule_changes_only_future(machine):
    """Sample semantics: gain value k is used at instant k, so it changes x from k+1 on."""
    sp = ramp_setpoints(n=200)
    kp = np.full(200, 1.2)
    base = oga_rs.simulate(machine, sp, kp={"Y": kp}, axes=("Y",))["Y"].to_numpy()
    kp2 = kp.copy()
    kp2[100] = 2.0
    changed = oga_rs.simulate(machine, sp, kp={"Y": kp2}, axes=("Y",))["Y"].to_numpy()
    assert np.array_equal(base[:101], changed[:101])
    assert not np.array_equal(base[101:], changed[101:])


def test_determinism_across_threads(machine):
    """Same inputs give bit-identical results regardless of rayon's thread count."""
    import subprocess
    import sys

    code = (
        "import oga_rs, polars as pl, hashlib;"
        "m=oga_rs.Machine.mikron_ucp710();"
        f"sp=pl.read_parquet({str(oga_rs.cli.DEMO_SETPOINTS)!r});"
        "r=oga_rs.simulate(m,sp,axes=('Y','Z','A'));"
        "print(hashlib.sha256(r.to_numpy().tobytes()).hexdigest())"
    )
    outs = set()
    for threads in ("1", "2"):
        env = dict(__import__("os").environ, RAYON_NUM_THREADS=threads)
        outs.add(
            subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
        )
    assert len(outs) == 1


@pytest.mark.parametrize(
    "mutate,match",
    [
        (
            lambda d: d.with_columns(
                pl.when(pl.int_range(pl.len()) == 7).then(float("nan")).otherwise(pl.col("Y")).alias("Y")
            ),
            r"setpoints.Y` at sample 7",
        ),
        (
            lambda d: d.with_columns(pl.when(pl.int_range(pl.len()) == 9).then(0.0).otherwise(pl.col("t")).alias("t")),
            r"`t` at sample 9",
        ),
        (lambda d: d.drop("Z"), r"lacks column"),
    ],
)
def test_bad_setpoints(machine, mutate, match):
    with pytest.raises(ValueError, match=match):
        oga_rs.simulate(machine, mutate(ramp_setpoints(n=50)))


def test_bad_gains(machine):
    sp = ramp_setpoints(n=50)
    with pytest.raises(ValueError, match="schedule has 49 values"):
        oga_rs.simulate(machine, sp, kp={"Y": np.ones(49)})
    with pytest.raises(ValueError, match=r"kf_Y` at sample 3"):
        kf = np.ones(50)
        kf[3] = -0.5
        oga_rs.simulate(machine, sp, kf={"Y": kf})
    with pytest.raises(ValueError, match="unknown axis"):
        oga_rs.simulate(machine, sp, kp={"Q": 1.0})
    with pytest.raises(ValueError, match="unknown axis"):
        oga_rs.simulate(machine, sp, axes=("Y", "W"))
    with pytest.raises(ValueError, match="not a multiple"):
        oga_rs.simulate(machine, sp.with_columns(pl.col("t") * 1.01))


def test_current_trace_at_current_loop_rate(machine):
    """(2.31)-(2.33): currents at T'_e; the per-sample max |ΔI| of the response is the
    max increment of the trace within each position interval."""
    sp = ramp_setpoints(n=40)
    r, cur = oga_rs.simulate(machine, sp, axes=("Y", "Z"), return_currents=True)
    tc = machine.data["machine"]["current_loop_period"]
    per = round(machine.te / tc)
    assert cur.height == 39 * per + 1
    assert cur["t"][1] - cur["t"][0] == pytest.approx(tc)
    i = cur["I_Y"].to_numpy()
    di = np.abs(np.diff(i)).reshape(39, per).max(axis=1)
    np.testing.assert_array_equal(di, r["Y_di_max"].to_numpy()[1:])
