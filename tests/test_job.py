"""Job files: template round trip, validation errors naming the key, malformed TOML."""

import tomllib
from pathlib import Path

import pytest

from oga_rs.job import JobError, default_template, load_job, parse_job

ROOT = Path(__file__).resolve().parents[1]


def _with(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def test_template_is_valid_toml_and_round_trips(tmp_path):
    text = default_template()
    data = tomllib.loads(text)
    assert data["cases"]["run"] == ["r0", "a2", "b3"]
    p = tmp_path / "job.toml"
    p.write_text(text)
    job = load_job(p)
    assert job.part.exists() and job.part.name == "thesis_like_yza.cl"
    assert job.machine == "mikron_ucp710" and job.controller == "p+ffw"
    assert job.feed == 3.0 and job.te is None and job.tilt_deg == 5.0
    assert job.tool == {"kind": "ball", "R": 5.0, "r": 5.0}
    assert [(c.name, c.method, c.gains) for c in job.cases] == [("r0", "r0", "fixed"), ("a2", "a", "kf"), ("b3", "b", "both")]
    assert job.cases[1].overrides == {"p0": 10, "k_l": 0.3}
    assert job.cases[2].overrides == {"p0": 5, "horizon": 25}
    assert job.initial_kp == {"Y": 1.2, "Z": 1.8, "A": 1.0}
    assert job.friction is True and job.report is True and job.export == "csv"
    # every key of the template is a key the parser knows (the template documents them all)
    assert load_job(p) == job


def test_bundled_example_job_parses():
    job = load_job(ROOT / "fixtures" / "jobs" / "short_demo.toml")
    assert job.part == (ROOT / "fixtures" / "jobs" / "../parts/thesis_like_yza.cl")
    assert job.r0_mode == "initial"


@pytest.mark.parametrize(
    "old,new,key",
    [
        ("feed = 3.0", "feed = 3.0\nfeeed = 2.0", "feeed"),
        ('kind = "ball"', 'kind = "ball"\nradius = 3', "tool.radius"),
        ("p0 = 10", "p0 = 10\nhorizn = 3", "cases.a2.horizn"),
        ("friction = true", "friction = true\nbacklash = true", "constraints.backlash"),
        ('export = "csv"', 'export = "csv"\nplots = 1', "outputs.plots"),
    ],
)
def test_unknown_key_is_named(old, new, key):
    with pytest.raises(JobError, match=rf"unknown key `{key}`"):
        parse_job(_with(default_template(), old, new))


@pytest.mark.parametrize(
    "old,new,match",
    [
        ("feed = 3.0", "feed = -1", r"`feed` must be > 0"),
        ("feed = 3.0", 'feed = "fast"', r"`feed` must be a number"),
        ('controller = "p+ffw"', 'controller = "pid"', r"`controller` must be one of"),
        ('controller = "p+ffw"', 'controller = "gpc"', r"gpc.*not yet supported"),
        ('kind = "ball"', 'kind = "conical"', r"`tool.kind`"),
        ('run = ["r0", "a2", "b3"]', 'run = ["r0", "a9"]', r"`cases.run`.*'a9'"),
        ('run = ["r0", "a2", "b3"]', 'run = ["r0", "a2"]', r"`cases.b3` has overrides"),
        ("p0 = 10", "p0 = 1", r"`cases.a2.p0` must be >= 2"),
        ("p0 = 10", "p0 = 10\nt0 = 2.0", r"`cases.a2.t0` must lie in \(0, 1\]"),
        ("horizon = 25", "horizon = 2.5", r"`cases.b3.horizon` must be an integer"),
        ("fixed_axes = []", 'fixed_axes = ["Q"]', r"`gains.fixed_axes` names unknown axis 'Q'"),
        ("initial_kp = { Y = 1.2,", "initial_kp = { W = 1.2,", r"`gains.initial_kp.W` is an unknown axis"),
        ('export = "csv"', 'export = "xlsx"', r"`outputs.export`"),
        ("report = true ", "report = 1 ", r"`outputs.report` must be true or false"),
    ],
)
def test_invalid_values_name_the_key(old, new, match):
    with pytest.raises(JobError, match=match):
        parse_job(_with(default_template(), old, new), "job.toml")


def test_missing_part_is_an_error():
    with pytest.raises(JobError, match="missing required key `part`"):
        parse_job('machine = "mikron_ucp710"\n')


def test_malformed_toml_reports_the_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('machine = "mikron_ucp710"\npart = "x.cl"\nfeed = = 3\n')
    with pytest.raises(JobError) as e:
        load_job(p)
    msg = str(e.value)
    assert "malformed TOML" in msg and "line 3" in msg and str(p) in msg
    assert "\n" not in msg


def test_missing_job_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="job file not found"):
        load_job(tmp_path / "nope.toml")
