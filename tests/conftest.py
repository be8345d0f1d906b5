import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"


@pytest.fixture(scope="session")
def machine():
    import oga_rs

    return oga_rs.Machine.mikron_ucp710()


@pytest.fixture(scope="session")
def calibration_module():
    sys.path.insert(0, str(FIXTURES / "calibration"))
    import calibrate_velocity_loops

    return calibrate_velocity_loops
