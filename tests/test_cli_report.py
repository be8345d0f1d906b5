"""`oga run`, `oga report`, `oga export`: success paths, outputs, failure exit codes."""

import json
import tomllib

import polars as pl
import pytest

import oga_rs
from oga_rs.cli import DEMO_PART, main
from oga_rs.search import SearchResult

pytest.importorskip("matplotlib")

JOB = """\
machine = "mikron_ucp710"
part = "short.cl"
feed = 3.0
[tool]
kind = "ball"
R = 5.0
[gains]
from_r0 = true
[cases]
run = ["r0", "a2", "b3"]
r0 = "initial"
[cases.a2]
p0 = 3
[cases.b3]
p0 = 3
horizon = 6
[outputs]
directory = "{out}"
report = {report}
export = "{export}"
"""


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("job")
    oga_rs.write_toolpath(oga_rs.read_toolpath(DEMO_PART).head(12), d / "short.cl")
    return d


def _job(workdir, name, out, report="false", export="none", **replace):
    text = JOB.format(out=out, report=report, export=export)
    for old, new in replace.items():
        text = text.replace(old, new)
    p = workdir / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def run_output(workdir):
    """One `oga --json run` with report and CSV export; later tests read its results."""
    out = workdir / "run"
    job = _job(workdir, "job.toml", out, report="true", export="csv")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["--json", "run", str(job)])
    assert rc == 0
    return out, json.loads(buf.getvalue())


def _err_line(capsys):
    out = capsys.readouterr()
    text = out.out + out.err
    lines = [l for l in text.strip().splitlines() if l.strip()]
    assert lines and lines[0].startswith("error:"), text
    assert "Traceback" not in text
    return lines[0]


# ------------------------------------------------------------------ oga run
def test_run_json_and_outputs(run_output):
    out, data = run_output
    assert [c["case"] for c in data["cases"]] == ["r0", "OGA(a2)", "OGA(b3)"]
    assert data["cases"][0]["improvement"] is None
    assert all(0 < c["mean_abs_um"] < float("inf") for c in data["cases"])
    assert data["paths"]["report"] == str(out / "index.html")
    for sub in ("r0", "OGA_a2", "OGA_b3"):
        assert (out / sub / "result.json").exists()
        assert (out / f"{sub}_gains.csv").exists()
    assert (out / "index.html").exists() and (out / "fig3_7_path.png").exists()
    assert pl.read_parquet(out / "summary.parquet")["case"].to_list() == ["r0", "OGA(a2)", "OGA(b3)"]
    # OGA cases start from r0's gains (from_r0), with the job's search settings
    a2 = SearchResult.load(out / "OGA_a2")
    assert a2.config["k_l"] == 0.3 and a2.gains == "kf"
    b3 = SearchResult.load(out / "OGA_b3")
    assert b3.config["horizon"] == 6 and b3.gains == "both"


def test_run_prints_table(workdir, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    job = _job(
        workdir,
        "table.toml",
        workdir / "table",
        **{'run = ["r0", "a2", "b3"]': 'run = ["r0", "a2"]', "[cases.b3]\np0 = 3\nhorizon = 6\n": ""},
    )
    assert main(["run", str(job)]) == 0
    out = capsys.readouterr().out
    assert "OGA(a2)" in out and "mean |ε_C|" in out and "r0" in out
    assert not (workdir / "table" / "index.html").exists()


def test_run_refuses_existing_output(run_output, workdir, capsys):
    out, _ = run_output
    job = _job(workdir, "again.toml", out)
    assert main(["run", str(job)]) == 2
    assert "exists" in _err_line(capsys)


def test_print_default(capsys):
    assert main(["run", "--print-default"]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    assert data["controller"] == "p+ffw" and "cases" in data and text.lstrip().startswith("#")


def test_run_without_job_is_usage_error(capsys):
    assert main(["run"]) == 2
    assert "job file" in _err_line(capsys)


def test_run_missing_job_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "job file not found" in _err_line(capsys)


def test_run_malformed_job(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text('part = "x.cl"\nfeed = [3\n')
    assert main(["run", str(p)]) == 2
    line = _err_line(capsys)
    assert "malformed TOML" in line and "line" in line


def test_run_unknown_key(workdir, capsys):
    job = _job(workdir, "unknown.toml", workdir / "u", **{"feed = 3.0": "feed = 3.0\nspindle = 12000"})
    assert main(["run", str(job)]) == 2
    assert "unknown key `spindle`" in _err_line(capsys)


def test_run_unknown_axis(workdir, capsys):
    job = _job(workdir, "axis.toml", workdir / "ax", **{"from_r0 = true": 'from_r0 = true\nfixed_axes = ["W"]'})
    assert main(["run", str(job)]) == 2
    assert "unknown axis 'W'" in _err_line(capsys)


def test_run_gpc_refuses_p_ffw_cases(workdir, capsys):
    """controller = "gpc" (Ch.4 §3.2): the RST loop has no K^P/K^F, so a job listing a2 is refused, naming the case."""
    job = _job(workdir, "gpc.toml", workdir / "g", **{"feed = 3.0": 'feed = 3.0\ncontroller = "gpc"'})
    assert main(["run", str(job)]) == 2
    err = _err_line(capsys)
    assert "lists 'a2'" in err and "only r0, a4 and b4" in err


def test_run_missing_part(workdir, capsys):
    job = _job(workdir, "nopart.toml", workdir / "np", **{'part = "short.cl"': 'part = "missing.cl"'})
    assert main(["run", str(job)]) == 2
    assert "part program not found" in _err_line(capsys)


# ------------------------------------------------------------------ oga report
def test_report_of_run_folder(run_output, tmp_path, capsys):
    out, _ = run_output
    assert main(["--json", "report", str(out), "-o", str(tmp_path / "rep")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["cases"] == ["r0", "OGA(a2)", "OGA(b3)"]
    assert (tmp_path / "rep" / "index.html").exists()
    assert len(data["figures"]) == 4 + 4 * 3


def test_report_of_several_result_folders(run_output, tmp_path, capsys):
    out, _ = run_output
    assert main(["report", str(out / "r0"), str(out / "OGA_b3"), "-o", str(tmp_path / "two")]) == 0
    assert "r0, OGA_b3" in capsys.readouterr().out
    page = (tmp_path / "two" / "index.html").read_text()
    assert page.count("data:image/png;base64,") == 4 + 4 * 2


def test_report_does_not_overwrite(run_output, capsys):
    out, _ = run_output
    assert main(["report", str(out)]) == 1
    assert "exists" in _err_line(capsys)


def test_report_missing_result(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "result not found" in _err_line(capsys)


def test_report_not_a_result(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no saved result" in _err_line(capsys)


# ------------------------------------------------------------------ oga export
def _csv(path):
    lines = path.read_text().splitlines()
    header = [l for l in lines if l.startswith("#")]
    table = pl.read_csv(path, comment_prefix="#")
    return header, table


def test_export_csv(run_output, tmp_path, capsys):
    out, _ = run_output
    f = tmp_path / "a2.csv"
    assert main(["export", str(out / "OGA_a2"), "--format", "csv", "-o", str(f)]) == 0
    header, table = _csv(f)
    res = SearchResult.load(out / "OGA_a2")
    assert any("Te = 0.006 s" in h for h in header)
    assert any("units" in h and "m/min/mm" in h for h in header)
    assert table.columns == ["k", "t", "kp_Y", "kf_Y", "kg_Y", "kp_Z", "kf_Z", "kg_Z", "kp_A", "kf_A", "kg_A"]
    assert table.height == res.schedule.height == res.response.height
    assert table["k"].to_list() == list(range(table.height))
    for c in ("t", "kf_Y", "kp_Z"):
        assert table[c].to_list() == res.schedule[c].to_list()


def test_export_json_selected_axes(run_output, tmp_path, capsys):
    out, _ = run_output
    f = tmp_path / "b3.json"
    assert main(["export", str(out), "--case", "OGA(b3)", "--format", "json", "--axes", "Y,A", "-o", str(f)]) == 0
    data = json.loads(f.read_text())
    meta, rows = data["metadata"], data["samples"]
    res = SearchResult.load(out / "OGA_b3")
    assert meta["te_s"] == pytest.approx(0.006) and meta["samples"] == len(rows) == res.schedule.height
    assert meta["axes"] == ["Y", "A"]
    assert "m/min/mm" in meta["units"]["kp_Y"] and meta["units"]["t"] == "s"
    assert list(rows[0]) == ["k", "t", "kp_Y", "kf_Y", "kg_Y", "kp_A", "kf_A", "kg_A"]
    assert [r["kp_Y"] for r in rows] == res.schedule["kp_Y"].to_list()


def test_export_to_stdout(run_output, capsys):
    out, _ = run_output
    assert main(["export", str(out / "r0")]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# oga-rs gain schedule") and "\nk,t,kp_Y" in text


def test_export_failures(run_output, tmp_path, capsys):
    out, _ = run_output
    assert main(["export", str(tmp_path / "nope")]) == 2
    assert "result not found" in _err_line(capsys)
    assert main(["export", str(out)]) == 2
    assert "--case" in _err_line(capsys)
    assert main(["export", str(out / "r0"), "--axes", "Y,Q"]) == 2
    assert "unknown axis 'Q'" in _err_line(capsys)
    assert main(["export", str(out / "r0"), "--axes", "X"]) == 2
    assert "no gain schedule" in _err_line(capsys)
    assert main(["export", str(out / "r0"), "--format", "xml"]) == 2
    capsys.readouterr()
    existing = out / "r0_gains.csv"
    assert main(["export", str(out / "r0"), "-o", str(existing)]) == 2
    assert "exists" in _err_line(capsys)


# ------------------------------------------------------------------ oga demo
def test_demo_writes_report(workdir, tmp_path, capsys):
    assert main(["--json", "demo", "--part", str(workdir / "short.cl"), "--quick", "-o", str(tmp_path / "demo")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["report"] == str(tmp_path / "demo" / "index.html")
    assert (tmp_path / "demo" / "fig3_13_gains_OGA_a2.png").exists()
    # and `oga report` re-reads the demo folder, in the demo's case order
    assert main(["--json", "report", str(tmp_path / "demo"), "--overwrite"]) == 0
    assert json.loads(capsys.readouterr().out)["cases"] == ["r0", "OGA(a2)", "OGA(b3)", "optimise"]
