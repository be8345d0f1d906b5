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


def test_y_identified_model_is_stable_and_close_to_3_1(machine):
    """The Y model identified from our (3.1)-calibrated drive: same structure as (3.1)
    (3rd-order den, b0 = 0), stable, steady-state gain 1. Its K^P,max is *not* 3.4
    (see fixtures/calibration/kp_max_report.md: the (3.1) step fit at 1.9 % RMS leaves
    less high-frequency gain than (3.1) itself)."""
    model = identify_axis(machine, "Y")
    assert len(model.velocity_den) == 4 and model.velocity_num[0] == 0.0
    assert np.sum(model.velocity_num) / np.sum(model.velocity_den) == pytest.approx(1.0, abs=0.01)
    assert 3.3 <= model.kp_max.k_max <= 4.5


def test_recorded_models_are_reproduced(machine):
    """fixtures/expected/identified_models.json is what the procedure gives on the bundled machine."""
    rec = json.loads(MODELS.read_text())["axes"]
    for axis, r in rec.items():
        model = identify_axis(machine, axis)
        np.testing.assert_allclose(model.velocity_num, r["velocity_num"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(model.velocity_den, r["velocity_den"], rtol=1e-9, atol=1e-12)
        assert model.kp_max.k_max == pytest.approx(r["kp_max"])
