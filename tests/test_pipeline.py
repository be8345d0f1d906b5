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
