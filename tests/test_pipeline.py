"""One job schema and one pipeline for `oga demo`, `oga run` and `oga batch`.

The cases are those of Table 3.9 (r0, OGA(a2), OGA(b2)); r0 at Table 3.2's
gains (``cases.r0 = "initial"``) keeps the tests fast.
"""

import pytest

import oga_rs
from oga_rs import batch
from oga_rs.cli import DEMO_PART, demo_job
from oga_rs.job import JobError, job_from_mapping, parse_job
from oga_rs.pipeline import run_job
from oga_rs.search import TABLE_3_2_KF, TABLE_3_2_KP, SearchResult

JOB = {
    "cases": {"run": ["r0", "a2", "b2"], "r0": "initial", "a2": {"p0": 3}, "b2": {"p0": 3, "horizon": 6}},
    "outputs": {"report": False, "export": "none"},
}


@pytest.fixture(scope="module")
def short_part(tmp_path_factory):
    p = tmp_path_factory.mktemp("part") / "short.cl"
    oga_rs.write_toolpath(oga_rs.read_toolpath(DEMO_PART).head(12), p)
    return p


@pytest.mark.parametrize("old,new", [("tilt", "tilt_deg"), ("yaw", "yaw_deg")])
def test_former_batch_spelling_is_an_error_naming_the_new_key(old, new, tmp_path):
    with pytest.raises(JobError, match=rf"`{old}` is now spelled `{new}`"):
        parse_job(f'part = "x.cl"\n{old} = 5.0\n', "job.toml")
    with pytest.raises(ValueError, match=rf"`{old}` is now spelled `{new}`"):
        batch.load_settings(settings={old: 5.0})


def test_r0_star_is_gone_with_a_hint():
    with pytest.raises(ValueError, match=r"unknown case 'r0\*'.*cases.r0 = \"search\""):
        batch.load_settings(settings={"cases": ["r0*"]})


def test_case_list_is_short_for_the_run_table(short_part):
    as_list = job_from_mapping({"cases": ["r0", "b2"]}, part=short_part)
    as_table = job_from_mapping({"cases": {"run": ["r0", "b2"]}}, part=short_part)
    assert as_list == as_table
    assert [(c.name, c.method, c.gains) for c in as_list.cases] == [("r0", "r0", "fixed"), ("b2", "b", "kf")]


def test_batch_settings_are_the_job_schema():
    s = batch.load_settings(settings={"tilt_deg": 3.0, "cases": {"run": ["r0", "a4"]}, "gains": {"fixed_axes": ["A"]}})
    assert s["tilt_deg"] == 3.0 and s["cases"] == {"run": ["r0", "a4"], "r0": "initial"}
    with pytest.raises(ValueError, match=r"`outputs.directory` is set by the batch"):
        batch.load_settings(settings={"outputs": {"directory": "x"}})
    with pytest.raises(ValueError, match=r"`part` is given by the library"):
        batch.load_settings(settings={"part": "x.cl"})


def test_demo_is_a_job():
    quick = demo_job(DEMO_PART, "mikron_ucp710", 3.0, DEMO_PART.parent, quick=True)
    assert [c.name for c in quick.cases] == ["r0", "a2", "b3", "optimise"]
    assert quick.r0_mode == "initial" and quick.cases[3].overrides == {"max_evaluations": 3000}
    assert demo_job(DEMO_PART, "mikron_ucp710", 3.0, DEMO_PART.parent, quick=False).r0_mode == "search"


def test_demo_t0_goes_into_the_oga_cases():
    """`oga demo --t0`: the T0 sweep of Table 3.8 by default, Table 3.9's best T0 (no override)
    with --quick, an explicit value or "sweep" in either mode."""
    full = demo_job(DEMO_PART, "mikron_ucp710", 3.0, DEMO_PART.parent, quick=False)
    quick = demo_job(DEMO_PART, "mikron_ucp710", 3.0, DEMO_PART.parent, quick=True)
    assert [c.overrides for c in full.cases[1:3]] == [{"t0": "sweep"}, {"t0": "sweep"}]
    assert [c.overrides for c in quick.cases[1:3]] == [{}, {}]
    for q in (False, True):
        for t0 in (0.05, "sweep"):
            job = demo_job(DEMO_PART, "mikron_ucp710", 3.0, DEMO_PART.parent, quick=q, t0=t0)
            assert [c.overrides for c in job.cases[1:3]] == [{"t0": t0}, {"t0": t0}]


def test_run_and_batch_give_the_same_results(short_part, tmp_path):
    """The same job through `run_job` and through a batch of one part: bit-identical
    contour errors (3.4), r0 at Table 3.2's gains, OGA started from r0's gains."""
    job = job_from_mapping({**JOB, "outputs": {**JOB["outputs"], "directory": str(tmp_path / "run")}}, part=short_part)
    out = run_job(job)
    assert list(out["results"]) == ["r0", "OGA(a2)", "OGA(b2)"]
    r0 = out["results"]["r0"]
    assert r0.config["kp"] == {a: TABLE_3_2_KP[a] for a in r0.config["kp"]}
    assert r0.config["kf"] == {a: TABLE_3_2_KF[a] for a in r0.config["kf"]}
    rows = {r["case"]: r for r in out["rows"]}
    assert rows["r0"]["improvement"] is None
    assert rows["OGA(b2)"]["improvement"] == pytest.approx(1 - rows["OGA(b2)"]["mean_abs_um"] / r0.mean_abs_um)

    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "short.cl").write_bytes(short_part.read_bytes())
    df = batch.run_batch(lib, JOB, out_dir=tmp_path / "batch", workers=1, progress=False)
    assert df["case"].to_list() == ["r0", "a2", "b2"] and (df["status"] == "ok").all()
    for case, label in (("r0", "r0"), ("a2", "OGA(a2)"), ("b2", "OGA(b2)")):
        row = df.filter(df["case"] == case).row(0, named=True)
        assert row["mean_abs_um"] == out["results"][label].mean_abs_um
        back = SearchResult.load(row["result_path"])
        assert back.schedule.equals(out["results"][label].schedule)


@pytest.fixture(scope="module")
def forty_block_part(tmp_path_factory):
    """The first 40 blocks of the thesis-like part: OGA(b2) at T0 = 0.5 ends far worse than
    Table 3.2's gains there (each decision is never worse than holding; the trajectory is)."""
    p = tmp_path_factory.mktemp("part40") / "forty.cl"
    oga_rs.write_toolpath(oga_rs.read_toolpath(DEMO_PART).head(40), p)
    return p


def test_a_case_worse_than_its_start_is_reported_not_raised(forty_block_part, tmp_path):
    """`run_job` catches WorseThanInitialWarning (pytest runs with filterwarnings=error, so an
    uncaught one would fail here): the run finishes, `search_warnings` names the case with
    both mean |ε_C| (3.4), the row carries vs_initial > 0; with `fallback = true` in the
    case the initial schedule comes back, flagged, and equals r0's."""
    cases = {"run": ["r0", "b2"], "r0": "initial", "b2": {"p0": 5, "t0": 0.5, "horizon": 8}}
    outputs = {"report": False, "export": "none", "overwrite": True}
    job = job_from_mapping(
        {"cases": cases, "outputs": {**outputs, "directory": str(tmp_path / "a")}}, part=forty_block_part
    )
    out = run_job(job)
    rows = {r["case"]: r for r in out["rows"]}
    assert rows["r0"]["vs_initial"] == 0.0 and rows["r0"]["fallback"] is False
    b2 = rows["OGA(b2)"]
    assert b2["vs_initial"] > 0.0 and b2["fallback"] is False
    assert len(out["search_warnings"]) == 1
    assert out["search_warnings"][0].startswith("OGA(b2): OGA(b) kf ended at mean |eps_C|")
    assert (
        f"{b2['mean_abs_um']:.4f} µm, worse than its initial gains' {rows['r0']['mean_abs_um']:.4f} µm"
        in (out["search_warnings"][0])
    )

    cases["b2"]["fallback"] = True
    job = job_from_mapping(
        {"cases": cases, "outputs": {**outputs, "directory": str(tmp_path / "b")}}, part=forty_block_part
    )
    out = run_job(job)
    rows = {r["case"]: r for r in out["rows"]}
    assert rows["OGA(b2)"]["fallback"] is True and rows["OGA(b2)"]["vs_initial"] == 0.0
    assert len(out["search_warnings"]) == 1 and "returning the initial schedule" in out["search_warnings"][0]
    assert out["results"]["OGA(b2)"].mean_abs_um == out["results"]["r0"].mean_abs_um
