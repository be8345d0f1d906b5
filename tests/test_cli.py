"""The `oga` CLI: demo, simulate, exit codes."""

import json
import subprocess
import sys

import polars as pl

import oga_rs
from oga_rs.cli import main


def test_demo_prints_table(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "Tracking errors" in out and "Y" in out and "J/Jmax" in out


def test_demo_json(capsys):
    assert main(["--json", "demo"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [a["axis"] for a in data["axes"]] == ["Y", "Z", "A"]
    assert all(a["max_abs_err"] > 0 for a in data["axes"])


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


def test_runtime_error_exit_1(tmp_path, capsys):
    out = tmp_path / "o.parquet"
    assert main(["simulate", str(oga_rs.cli.DEMO_SETPOINTS), "-o", str(out), "--axes", "Y,W"]) == 1
    assert "unknown axis" in capsys.readouterr().out


def test_console_script_installed():
    r = subprocess.run([sys.executable, "-m", "oga_rs.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "oga-rs" in r.stdout
