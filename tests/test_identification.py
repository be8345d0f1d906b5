"""Identification of the project's own linear models (Ch.3 §1.2) and Table 3.1's K^P,max."""

import json
from pathlib import Path

import numpy as np
import pytest

from oga_rs.identification import identify_axis

MODELS = Path(__file__).resolve().parents[1] / "fixtures" / "expected" / "identified_models.json"


@pytest.mark.parametrize("axis", ["Z", "A"])
def test_kp_max_of_table_3_1_for_z_and_a(machine, axis):
    """Table 3.1: K^P,max = 2.7 for Z and A from GM >= 15 dB, PM >= 70 deg (2.28) on the
    identified position open loop (3.3)-style, 0.1 grid."""
    model = identify_axis(machine, axis)
    assert model.kp_max.k_max == pytest.approx(2.7, abs=1e-9)
    assert 2.7 <= model.kp_max.k_exact < 2.8
    assert model.kp_max.gm_db >= 15.0 - 1e-9 and model.kp_max.pm_deg >= 70.0 - 1e-9


def test_y_kp_max_of_table_3_1(machine):
    """Table 3.1 / (3.3): K_Y^P,max = 3.4 (GM >= 15 dB, PM >= 70 deg (2.28), 0.1 grid) on the
    model identified from our calibrated drive by the §1.2 procedure; same structure as (3.1)
    (3rd-order den, b0 = 0), steady-state gain 1, gain margin binding as for (3.3)."""
    model = identify_axis(machine, "Y")
    assert len(model.velocity_den) == 4 and model.velocity_num[0] == 0.0
    assert np.sum(model.velocity_num) / np.sum(model.velocity_den) == pytest.approx(1.0, abs=0.01)
    assert model.kp_max.k_max == pytest.approx(3.4, abs=1e-9)
    assert 3.4 <= model.kp_max.k_exact < 3.5
    assert model.kp_max.binding == "gain margin"


def test_speed_feedback_dead_time_lowers_y_kp_max(machine):
    """The drive element that brings Y to Table 3.1: the dead time of the speed actual value
    adds phase lag near the 6 ms Nyquist frequency, so the identified K^P,max (2.39) falls as
    the dead time grows (other parameters as calibrated)."""
    exact = [
        identify_axis(machine.with_values({"axes.Y.velocity_pi.feedback_delay": d}), "Y").kp_max.k_exact
        for d in (0.0, 0.0005, 0.001)
    ]
    assert exact[0] > exact[1] > exact[2]
    assert exact[0] >= 3.6  # without it, the same PI gains identify outside 3.4 +- 0.1


def test_identification_runs_without_the_current_clamp(machine):
    """§1.2 identifies the thesis's model (friction only, Ch.2 §1): clamp off by default."""
    default = identify_axis(machine, "Y")
    explicit = identify_axis(machine, "Y", saturate_current=False)
    clamped = identify_axis(machine, "Y", saturate_current=True)
    np.testing.assert_array_equal(default.velocity_num, explicit.velocity_num)
    assert clamped.velocity_num[1] < default.velocity_num[1]


def test_recorded_models_are_reproduced(machine):
    """fixtures/expected/identified_models.json is what the procedure gives on the bundled machine."""
    rec = json.loads(MODELS.read_text())["axes"]
    for axis, r in rec.items():
        model = identify_axis(machine, axis)
        np.testing.assert_allclose(model.velocity_num, r["velocity_num"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(model.velocity_den, r["velocity_den"], rtol=1e-9, atol=1e-12)
        assert model.kp_max.k_max == pytest.approx(r["kp_max"])
