"""Machine description: Tables 2.2, 3.1, 3.3, A.1 and file validation."""

import math
from pathlib import Path

import pytest

import oga_rs
from oga_rs import Machine

ROOT = Path(__file__).resolve().parents[1]
MACHINE_FILE = ROOT / "fixtures" / "machines" / "mikron_ucp710.toml"


def test_bundled_equals_fixture_file():
    assert Machine.from_toml(MACHINE_FILE) == Machine.mikron_ucp710()


def test_tables_2_2_3_1_3_3_a_1(machine):
    """Table 2.2 limits, Table 3.1 ranges, Table 3.3 nominal gains, Table A.1 friction, (2.37) I^n."""
    y, z, a = machine.axis("Y"), machine.axis("Z"), machine.axis("A")
    assert [y["limits"]["v_max"], z["limits"]["v_max"], a["limits"]["v_max"], machine.axis("C")["limits"]["v_max"]] == [
        30,
        30,
        15,
        20,
    ]
    assert math.isclose(a["limits"]["a_max"], 0.83 * 2 * math.pi)
    assert math.isclose(machine.axis("C")["limits"]["j_max"], 100 * 2 * math.pi)
    assert (
        machine.kp_range("Y") == (0.9, 3.4)
        and machine.kp_range("Z") == (0.9, 2.7)
        and machine.kp_range("A") == (0.9, 2.7)
    )
    assert (
        machine.kf_range("Y") == (0.0, 1.08)
        and machine.kf_range("Z") == (0.0, 1.95)
        and machine.kf_range("A") == (0.0, 1.52)
    )
    assert [y["gains"]["kp_nominal"], z["gains"]["kp_nominal"], a["gains"]["kp_nominal"]] == [1.5, 3.5, 1.0]
    assert [y["current_limit"]["nominal"], z["current_limit"]["nominal"], a["current_limit"]["nominal"]] == [
        26.2,
        26.2,
        42.7,
    ]
    assert {k: y["friction"][k] for k in ("a", "b", "c", "d", "i0")} == {
        "a": 1.253,
        "b": 0.01895,
        "c": -0.3629,
        "d": -0.4026,
        "i0": 0.890,
    }
    assert y["friction"]["law"] == "stiction" and y["friction_compensation"]["enabled"] is False
    assert machine.te == 0.006
    assert machine.current_increment_limit("Y") == pytest.approx(0.02 * 26.2)


def test_to_toml_round_trip_and_no_overwrite(machine, tmp_path):
    p = machine.to_toml(tmp_path / "m.toml")
    assert Machine.from_toml(p) == machine
    with pytest.raises(FileExistsError):
        machine.to_toml(p)
    machine.to_toml(p, overwrite=True)


def _broken(tmp_path, old, new):
    text = MACHINE_FILE.read_text()
    assert old in text
    p = tmp_path / "broken.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    "old,new,field",
    [
        ("te = 0.006 ", "te = -0.006 ", "machine.te"),
        ("velocity_loop_period = 0.000125", "velocity_loop_period = 0.0007", "machine.velocity_loop_period"),
        ("kp_range = [0.9, 3.4]   # admissible K^P, Table 3.1", "kp_range = [3.4, 0.9]", "axes.Y.gains.kp_range"),
        ("i0 = 0.890", "i0 = nan", "axes.Y.friction.i0"),
        ("tool_length = 100.0", "tool_length = 100.0\nbogus_key = 1", "bogus_key"),
        ("tool_length = 100.0", "", "tool_length"),
    ],
)
def test_validation_names_the_field(tmp_path, old, new, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.").replace("[", r"\[")):
        Machine.from_toml(_broken(tmp_path, old, new))


def test_with_values_is_validated(machine):
    m2 = machine.with_values({"axes.Y.velocity_pi.kp": 0.8})
    assert m2.axis("Y")["velocity_pi"]["kp"] == 0.8 and machine.axis("Y")["velocity_pi"]["kp"] != 0.8
    with pytest.raises(ValueError, match="axes.Y.velocity_pi.kp"):
        machine.with_values({"axes.Y.velocity_pi.kp": -1.0})
    with pytest.raises(ValueError, match="nope"):
        machine.with_values({"axes.Y.nope": 1.0})


def test_feedback_delay_round_trips_defaults_and_is_validated(machine, tmp_path):
    """The speed-feedback dead time of the velocity PI (rust/src/drive.rs): written by
    to_toml, 0 when absent (the drive before the field existed), a multiple of the
    velocity-loop period, named in errors."""
    assert machine.axis("Y")["velocity_pi"]["feedback_delay"] == pytest.approx(0.001)
    m2 = machine.with_values({"axes.Y.velocity_pi.feedback_delay": 0.000375})
    p = m2.to_toml(tmp_path / "m.toml")
    back = Machine.from_toml(p)
    assert back == m2 and back.axis("Y")["velocity_pi"]["feedback_delay"] == 0.000375
    old = MACHINE_FILE.read_text()
    text = "\n".join(line for line in old.splitlines() if not line.startswith("feedback_delay"))
    assert text != old
    absent = Machine.from_toml_text(text)
    assert all(absent.axis(a)["velocity_pi"]["feedback_delay"] == 0.0 for a in oga_rs.machine.AXES)
    for bad, why in [(-0.001, ">= 0"), (0.0003, "not a multiple"), (0.0045, "longer than")]:
        with pytest.raises(ValueError, match=r"axes\.Z\.velocity_pi\.feedback_delay.*" + why):
            machine.with_values({"axes.Z.velocity_pi.feedback_delay": bad})


def test_unknown_axis(machine):
    with pytest.raises(ValueError, match="unknown axis"):
        machine.axis("B")
