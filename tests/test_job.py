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
    assert [(c.name, c.method, c.gains) for c in job.cases] == [
        ("r0", "r0", "fixed"),
        ("a2", "a", "kf"),
        ("b3", "b", "both"),
    ]
    # The template runs Table 3.8's T0 sweep by default (issue 18).
    assert job.cases[1].overrides == {"p0": 10, "t0": "sweep", "k_l": 0.3}
    assert job.cases[2].overrides == {"p0": 5, "t0": "sweep", "horizon": 25}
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
        ("friction = true", "friction = true\n[plan]\ninterp = 1", "plan.interp"),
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
        (
            'controller = "p+ffw"',
            'controller = "gpc"',
            r"`cases.run` lists 'a2', but the GPC \(RST\) controller has no K\^P",
        ),
        ('controller = "p+ffw"', 'controller = "gpc"\n[gpc]\nlambda = 0.001\nalpha = 2', r"unknown key `gpc.alpha`"),
        ('controller = "p+ffw"', "[gpc]\nn2 = 12", r"`gpc` is given but `controller` = \"p\+ffw\""),
        ('kind = "ball"', 'kind = "conical"', r"`tool.kind`"),
        ('run = ["r0", "a2", "b3"]', 'run = ["r0", "a9"]', r"`cases.run`.*'a9'"),
        ('run = ["r0", "a2", "b3"]', 'run = ["r0", "a2"]', r"`cases.b3` has overrides"),
        ("p0 = 10", "p0 = 1", r"`cases.a2.p0` must be >= 2"),
        ('t0 = "sweep"', "t0 = 2.0", r"`cases.a2.t0` must lie in \(0, 1\]"),
        ('t0 = "sweep"', 't0 = "best"', r"`cases.a2.t0` must be a number in \(0, 1\] \(2.55\) or \"sweep\""),
        ("horizon = 25", "horizon = 2.5", r"`cases.b3.horizon` must be an integer"),
        ("fixed_axes = []", 'fixed_axes = ["Q"]', r"`gains.fixed_axes` names unknown axis 'Q'"),
        ("initial_kp = { Y = 1.2,", "initial_kp = { W = 1.2,", r"`gains.initial_kp.W` is an unknown axis"),
        ('export = "csv"', 'export = "xlsx"', r"`outputs.export`"),
        ("report = true ", "report = 1 ", r"`outputs.report` must be true or false"),
        (
            "friction = true",
            'friction = true\n[plan]\nflips = "skip"',
            r"`plan.flips` must be one of 'error', 'retract'",
        ),
        ("friction = true", "friction = true\n[plan]\nfeed_override = -1", r"`plan.feed_override` must be > 0"),
        (
            "friction = true",
            'friction = true\n[plan]\naxis_gate_deg = "wide"',
            r"`plan.axis_gate_deg` must be a number",
        ),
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


GPC_JOB = ROOT / "fixtures" / "jobs" / "gpc_3axis.toml"


def test_gpc_job_parses_and_checks_its_model():
    """controller = "gpc" (Ch.4 §3): the bundled job; the default model (4.10) is at Te = 1 ms."""
    job = load_job(GPC_JOB)
    assert job.controller == "gpc" and job.te == 0.001
    assert job.gpc == {"lam": {"Y": 0.0002, "Z": 0.001}}
    assert [(c.name, c.gains) for c in job.cases] == [("r0", "fixed"), ("a4", "global")]
    text = GPC_JOB.read_text()
    with pytest.raises(JobError, match=r"`te` = 0.006 s, but the default GPC model \(4.10\)"):
        parse_job(_with(text, "te = 0.001", "te = 0.006"), "job.toml")
    with pytest.raises(JobError, match=r"needs both `a` and `b`"):
        parse_job(_with(text, "[gpc]", "[gpc]\na = [1.0, -1.0]"), "job.toml")
    with pytest.raises(JobError, match=r"`gpc.c_factors` must be a list"):
        parse_job(_with(text, "[gpc]", "[gpc]\nc_factors = [1.0, -0.8]"), "job.toml")
    # another model at another Te is accepted as given
    job = parse_job(
        _with(text, "te = 0.001", "te = 0.006").replace("[gpc]", "[gpc]\na = [1.0, -1.5, 0.5]\nb = [0.01]"), "job.toml"
    )
    assert job.gpc["a"] == [1.0, -1.5, 0.5]


def test_gpc_job_runs_f2a_and_f2b(tmp_path):
    """`oga run` with controller = "gpc": r0 is the GPC at K^global = 1 (f2a), a4 is
    GPC + OGA(a4) (f2b) with K^global in [0.9 (Table 4.6), Ch.4 §3.2 bound]."""
    import numpy as np

    from oga_rs import gpc, search
    from oga_rs.job import run_job

    text = (
        GPC_JOB.read_text()
        .replace("../parts/", str(ROOT / "fixtures" / "parts") + "/")
        .replace("report = true", "report = false")
    )
    job = parse_job(text.replace('directory = "oga-run-gpc"', f'directory = "{tmp_path / "out"}"'), "job.toml")
    out = run_job(job)
    r0, f2b = out["results"]["r0"], out["results"]["GPC+OGA(a4)"]
    assert r0.config["controller"] == f2b.config["controller"] == "gpc"
    for a in ("Y", "Z"):
        np.testing.assert_array_equal(r0.schedule[f"kg_{a}"].to_numpy(), 1.0)
        lo, hi = f2b.config["kglobal_ranges"][a]
        assert lo == 0.9
        kg = f2b.schedule[f"kg_{a}"].to_numpy()
        assert kg.min() >= lo - 1e-12 and kg.max() <= hi + 1e-12
    import oga_rs

    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(
        m, oga_rs.read_toolpath(ROOT / "fixtures" / "parts" / "thesis_like_yz_3axis.cl"), feed=3.0, te=0.001
    )
    ref = gpc.simulate_nonlinear(m, sp, gpc.design_table_4_5(), axes=("Y", "Z"))
    np.testing.assert_array_equal(ref["Y"].to_numpy(), r0.response["Y"].to_numpy())
    back = search.SearchResult.load(out["paths"]["results"]["GPC+OGA(a4)"])
    assert back.config["rst"]["Y"]["t_first_power"] == -1
    assert (tmp_path / "out" / "GPC+OGA_a4_gains.csv").exists()


def test_plan_table_reaches_the_planner(tmp_path):
    """[plan] holds keyword arguments of `oga_rs.plan` (the job file had no way to choose
    the interpolation, the flip handling, the feed override or the gates): the run plans
    with them, here a feed override of 0.5 (twice the cycle time on the feed moves) and
    linear interpolation, and gets the samples of calling `plan` with them."""
    import oga_rs
    from oga_rs.job import run_job

    text = (
        (ROOT / "fixtures" / "jobs" / "short_demo.toml")
        .read_text()
        .replace("../parts/", str(ROOT / "fixtures" / "parts") + "/")
        .replace("report = true", "report = false")
        .replace('run = ["r0", "a2", "b3"]', 'run = ["r0"]')
        .replace("[cases.a2]\np0 = 5\n\n[cases.b3]\np0 = 3\nhorizon = 10\n", "")
        .replace('directory = "oga-run-short"', f'directory = "{tmp_path / "out"}"')
    )
    job = parse_job(text + '\n[plan]\nfeed_override = 0.5\ninterpolation = "linear"\n', "job.toml")
    assert job.plan == {"feed_override": 0.5, "interpolation": "linear"}
    out = run_job(job)
    m = oga_rs.Machine.mikron_ucp710()
    tp = oga_rs.read_toolpath(job.part, travel=m)
    want = oga_rs.plan(m, tp, feed=3.0, feed_override=0.5, interpolation="linear")
    assert out["samples"] == want.height
    assert out["samples"] != oga_rs.plan(m, tp, feed=3.0).height
