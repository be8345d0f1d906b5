"""The `oga` CLI: demo, simulate, exit codes."""

import json
import re
import subprocess
import sys

import polars as pl
import pytest

import oga_rs
from oga_rs.cli import main


@pytest.fixture(scope="module")
def short_part(tmp_path_factory):
    """The first 40 blocks of the bundled thesis-like part, as an APT CL file."""
    tp = oga_rs.read_toolpath(oga_rs.cli.DEMO_PART).head(12)
    p = tmp_path_factory.mktemp("part") / "short.cl"
    oga_rs.write_toolpath(tp, p)
    return p


def test_demo_prints_table(short_part, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    assert main(["demo", "--part", str(short_part), "--quick", "-o", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "OGA(a2)" in out and "OGA(b3)" in out and "optimise" in out and "mean |ε_C|" in out
    assert (tmp_path / "rep" / "summary.parquet").exists()
    assert (tmp_path / "rep" / "OGA_b3" / "result.json").exists()


def test_demo_json(short_part, tmp_path, capsys):
    assert main(["--json", "demo", "--part", str(short_part), "--quick", "-o", str(tmp_path / "rep")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [c["case"] for c in data["cases"]] == ["r0", "OGA(a2)", "OGA(b3)", "optimise"]
    assert all(0 < c["mean_abs_um"] < float("inf") for c in data["cases"])
    # the optimiser is warm-started from r0 and never returns a worse schedule (issue 8)
    mean = {c["case"]: c["mean_abs_um"] for c in data["cases"]}
    assert mean["optimise"] <= mean["r0"]


def test_plan_command(short_part, tmp_path, capsys):
    out = tmp_path / "sp.parquet"
    assert main(["--json", "plan", str(short_part), "-o", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    sp = pl.read_parquet(out)
    assert sp.height == info["samples"] and {"t", "s", "X", "Y", "Z", "A", "C", "feed"} <= set(sp.columns)
    assert main(["plan", str(short_part), "-o", str(out)]) == 2
    assert main(["plan", str(tmp_path / "nope.cl"), "-o", str(tmp_path / "x.parquet")]) == 2
    # the planner's options reach `oga_rs.plan`: the samples of calling it with them
    opts = ["--interpolation", "linear", "--feed-override", "0.5", "--flips", "retract", "--axis-gate-deg", "0.4"]
    capsys.readouterr()
    assert main(["--json", "plan", str(short_part), "-o", str(out), "--overwrite", *opts]) == 0
    m = oga_rs.Machine.mikron_ucp710()
    want = oga_rs.plan(
        m,
        oga_rs.read_toolpath(short_part, travel=m),
        interpolation="linear",
        feed_override=0.5,
        flips="retract",
        axis_gate_deg=0.4,
    )
    assert json.loads(capsys.readouterr().out)["samples"] == want.height != sp.height
    assert main(["plan", str(short_part), "-o", str(out), "--overwrite", "--flips", "skip"]) == 2


def test_simulate_writes_parquet_and_refuses_overwrite(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ["simulate", str(oga_rs.cli.DEMO_SETPOINTS), "-o", str(out), "--kp", "Y=1.2", "--kf", "Y=0.9"]
    assert main(args) == 0
    r = pl.read_parquet(out)
    assert r["kp_Y"][0] == 1.2 and "Y_err" in r.columns
    assert main(args) == 2
    assert "exists" in capsys.readouterr().out


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "missing.parquet"), "-o", str(tmp_path / "o.parquet")]) == 2
    assert main(["simulate", str(oga_rs.cli.DEMO_SETPOINTS), "-o", str(tmp_path / "o.parquet"), "--kp", "Y"]) == 2
    assert main(["nosuchcommand"]) == 2


@pytest.mark.parametrize(
    ("value", "message"), [("best", 'expected "sweep" or a number'), ("2", r"must lie in \(0, 1\]")]
)
def test_demo_t0_is_checked_before_anything_runs(value, message, tmp_path, capsys):
    """`oga demo --t0`: "sweep" or T0 in (0, 1] (2.55); anything else is a usage error naming it."""
    assert main(["demo", "--t0", value, "-o", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert "--t0" in err and re.search(message, err)
    assert not (tmp_path / "rep").exists()


def test_runtime_error_exit_1(tmp_path, capsys):
    out = tmp_path / "o.parquet"
    assert main(["simulate", str(oga_rs.cli.DEMO_SETPOINTS), "-o", str(out), "--axes", "Y,W"]) == 1
    assert "unknown axis" in capsys.readouterr().out


def test_console_script_installed():
    r = subprocess.run([sys.executable, "-m", "oga_rs.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "oga-rs" in r.stdout
