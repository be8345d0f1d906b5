"""`oga batch`: part libraries on local processes and on a real dask.distributed LocalCluster."""

import json
import math
import socket

import numpy as np
import polars as pl
import pytest

import oga_rs
from conftest import FIXTURES
from oga_rs import batch
from oga_rs.cli import main

SETTINGS = {"cases": ["r0", "b2"], "config": {"p0": 3, "horizon": 6}}


def _arc_part(n: int = 14) -> pl.DataFrame:
    """A generated part: 4 mm straight in +Y, then a 30° arc of radius 8 mm
    bending up in Z (Y-Z plane, x = 0), the thesis part's tool orientation
    (tilt 5°; a steeper arc would bring the feed parallel to the tool axis)."""
    pts = [(0.0, -1.0 + 4.0 * t / 4, 0.0) for t in range(5)]
    for th in np.linspace(0, math.pi / 6, n - 5 + 1)[1:]:
        pts.append((0.0, 3.0 + 8.0 * math.sin(th), 8.0 * (1 - math.cos(th))))
    tilt = math.radians(5.0)
    i, j, k = 0.0, math.sin(tilt), math.cos(tilt)
    return pl.DataFrame(
        {
            "x": [p[0] for p in pts],
            "y": [p[1] for p in pts],
            "z": [p[2] for p in pts],
            "i": [i] * len(pts),
            "j": [j] * len(pts),
            "k": [k] * len(pts),
        }
    )


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    lib = tmp_path_factory.mktemp("library")
    parts = FIXTURES / "parts"
    oga_rs.write_toolpath(oga_rs.read_toolpath(parts / "thesis_like_yza.cl").head(12), lib / "yza.cl")
    oga_rs.write_toolpath(oga_rs.read_toolpath(parts / "freeform_5axis.cl").head(15), lib / "freeform.cl")
    oga_rs.write_toolpath(_arc_part(), lib / "arc.csv")
    (lib / "broken.cl").write_text("PARTNO/BROKEN\nGOTO/1.0,2.0\nGOTO/not,a,number,0,0,1\n")
    (lib / "notes.txt").write_text("not a part program\n")
    return lib


@pytest.fixture(scope="module")
def local_run(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("out_local")
    df = batch.run_batch(library, SETTINGS, out_dir=out, engine="local", workers=2, progress=False)
    return out, df, batch.last_run_counts()


def test_local_engine_one_row_per_part_and_case(local_run):
    out, df, counts = local_run
    assert counts == {"parts": 4, "skipped": 0, "run": 4, "failed": 1}
    ok = df.filter(pl.col("status") == "ok")
    assert sorted(set(ok["part"])) == ["arc", "freeform", "yza"]
    assert ok.height == 3 * 2
    assert ok.group_by("part").agg(pl.col("case")).sort("part")["case"].to_list() == [["r0", "b2"]] * 3
    assert ok["samples"].min() > 10
    assert (ok["mean_abs_um"] > 0).all() and (ok["max_abs_um"] >= ok["mean_abs_um"]).all()
    # improvement is against the first case (r0) of the same part
    for part in ok.partition_by("part"):
        r0, b2 = part.row(0, named=True), part.row(1, named=True)
        assert r0["improvement"] is None
        assert b2["improvement"] == pytest.approx(1 - b2["mean_abs_um"] / r0["mean_abs_um"])
        for r in (r0, b2):
            res = oga_rs.search.SearchResult.load(r["result_path"])
            assert res.mean_abs_um == r["mean_abs_um"]
    bad = df.filter(pl.col("status") == "error")
    assert bad.height == 1 and bad["part"][0] == "broken"
    assert bad["case"][0] is None and bad["error"][0]
    # one table, on disk, same content as returned
    assert pl.read_parquet(out / "batch_results.parquet").equals(df)
    assert not list(out.glob(".*.tmp"))


def test_rerun_skips_done_parts(local_run, library):
    out, df, _ = local_run
    marker = out / "yza" / "done.json"
    mtime = marker.stat().st_mtime_ns
    df2 = batch.run_batch(library, SETTINGS, out_dir=out, engine="local", workers=2, progress=False)
    counts = batch.last_run_counts()
    # the three good parts come from their markers, the broken one is retried
    assert counts == {"parts": 4, "skipped": 3, "run": 1, "failed": 1}
    assert marker.stat().st_mtime_ns == mtime
    assert df2.drop("time_s").equals(df.drop("time_s"))
    assert df2.filter(pl.col("status") == "ok").equals(df.filter(pl.col("status") == "ok"))


def test_changed_settings_or_override_rerun_part(local_run, library, tmp_path):
    out, df, _ = local_run
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "yza.cl").write_bytes((library / "yza.cl").read_bytes())
    (lib / "arc.csv").write_bytes((library / "arc.csv").read_bytes())
    (lib / "arc.job.toml").write_text("cases = ['r0']\nfeed = 2.0\n")
    res = batch.run_batch(lib, SETTINGS, out_dir=tmp_path / "o", workers=1, progress=False)
    arc = res.filter(pl.col("part") == "arc")
    assert arc["case"].to_list() == ["r0"] and arc["status"].to_list() == ["ok"]
    yza_ref = df.filter(pl.col("part") == "yza")
    assert res.filter(pl.col("part") == "yza")["mean_abs_um"].to_list() == yza_ref["mean_abs_um"].to_list()
    # an unknown key in an override file is that part's error only
    (lib / "arc.job.toml").write_text("cases = ['r0']\nspeed = 2.0\n")
    res = batch.run_batch(lib, SETTINGS, out_dir=tmp_path / "o", workers=1, progress=False)
    assert batch.last_run_counts()["skipped"] == 1  # yza unchanged
    arc = res.filter(pl.col("part") == "arc").row(0, named=True)
    assert arc["status"] == "error" and "speed" in arc["error"] and "arc.job.toml" in arc["error"]
    assert res.filter(pl.col("part") == "yza")["status"].to_list() == ["ok", "ok"]


def test_bad_settings_raise_before_running(library, tmp_path):
    with pytest.raises(ValueError, match="unknown case"):
        batch.run_batch(library, {"cases": ["r0", "c9"]}, out_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="unknown setting"):
        batch.run_batch(library, {"feedrate": 2}, out_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="config"):
        batch.run_batch(library, {"config": {"p00": 3}}, out_dir=tmp_path, progress=False)
    with pytest.raises(FileNotFoundError):
        batch.run_batch(tmp_path / "nope", out_dir=tmp_path, progress=False)


def test_dask_local_cluster_matches_local(local_run, library, tmp_path):
    pytest.importorskip("distributed")
    _, ref, _ = local_run
    df = batch.run_batch(library, SETTINGS, out_dir=tmp_path / "dask", engine="dask", workers=2, progress=False)
    assert batch.last_run_counts() == {"parts": 4, "skipped": 0, "run": 4, "failed": 1}
    cols = ["part", "case", "samples", "mean_abs_um", "max_abs_um", "improvement", "status"]
    # bit-identical metrics: the same task code on another process pool
    assert df.select(cols).equals(ref.select(cols))
    assert (tmp_path / "dask" / "batch_results.parquet").exists()
    assert (tmp_path / "dask" / "yza" / "b2" / "result.json").exists()


def test_dask_engine_starts_when_another_cluster_holds_port_8787(library, tmp_path):
    """The scheduler's HTTP routes default to port 8787 even without a dashboard;
    with another cluster on it, distributed moves to a free port and warns,
    which (under filterwarnings = error, as in a user's strict test suite)
    failed the whole batch ("Cluster failed to start"). Holding the port here
    reproduces it; the batch must run."""
    pytest.importorskip("distributed")
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        holder.bind(("0.0.0.0", 8787))
        holder.listen(1)
    except OSError:
        pass  # something else holds 8787 already: the same situation
    try:
        one = tmp_path / "one"
        one.mkdir()
        (one / "yza.cl").write_bytes((library / "yza.cl").read_bytes())
        df = batch.run_batch(one, SETTINGS, out_dir=tmp_path / "out", engine="dask", workers=1, progress=False)
        assert batch.last_run_counts()["failed"] == 0 and df.height >= 1
    finally:
        holder.close()


def test_cli_batch(library, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    good = tmp_path / "good"
    good.mkdir()
    (good / "yza.cl").write_bytes((library / "yza.cl").read_bytes())
    job = tmp_path / "job.toml"
    job.write_text("cases = ['r0', 'b2']\nfeed = 3.0\n[config]\np0 = 3\nhorizon = 6\n")
    out = tmp_path / "out"
    assert main(["batch", str(good), "--job", str(job), "--workers", "1", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "yza" in text and "b2" in text
    assert main(["--json", "batch", str(good), "--job", str(job), "-o", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["skipped"] == 1 and [r["case"] for r in info["rows"]] == ["r0", "b2"]
    # a library with a broken part: rows for all, exit 1
    assert main(["--json", "batch", str(library), "--job", str(job), "--workers", "2", "-o", str(tmp_path / "o2")]) == 1
    info = json.loads(capsys.readouterr().out)
    assert info["failed"] == 1 and len(info["rows"]) == 7


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["batch", "/nonexistent/library"], "library folder not found"),
        (["batch", "{lib}", "--job", "/nonexistent/job.toml"], "job file not found"),
        (["batch", "{lib}", "--job", "{badjob}"], "unknown case"),
        (["batch", "{lib}", "--job", "{badtoml}"], "malformed TOML"),
        (["batch", "{lib}", "--scheduler", "tcp://127.0.0.1:1"], "--engine dask"),
        (["batch", "{lib}", "--engine", "spark"], "invalid choice"),
    ],
)
def test_cli_batch_usage_errors(argv, needle, library, tmp_path, capsys):
    badjob = tmp_path / "bad.toml"
    badjob.write_text("cases = ['r7']\n")
    badtoml = tmp_path / "badtoml.toml"
    badtoml.write_text("cases = [\n")
    argv = [a.format(lib=library, badjob=badjob, badtoml=badtoml) for a in argv]
    assert main(argv) == 2
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert needle in text
    assert "Traceback" not in text


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_interrupt_keeps_finished_parts_and_resumes(engine, library, tmp_path):
    """Ctrl-C (here: raised from the per-part callback, in the driver like a
    real SIGINT) cancels the rest, keeps the finished parts, and a re-run
    completes the batch."""
    if engine == "dask":
        pytest.importorskip("distributed")
    out = tmp_path / "out"
    seen = []

    def stop_after_first(name, rows):
        seen.append(name)
        raise KeyboardInterrupt

    with pytest.raises(batch.BatchInterrupted) as exc:
        batch.run_batch(
            library, SETTINGS, out_dir=out, engine=engine, workers=1, progress=False, on_part=stop_after_first
        )
    table = pl.read_parquet(out / "batch_results.parquet")
    assert table.equals(exc.value.table)
    assert seen and set(table["part"]) >= set(seen)
    df = batch.run_batch(library, SETTINGS, out_dir=out, engine=engine, workers=2, progress=False)
    counts = batch.last_run_counts()
    assert counts["parts"] == 4 and counts["run"] + counts["skipped"] == 4
    assert counts["skipped"] >= (0 if seen == ["broken"] else 1)
    assert df.filter(pl.col("status") == "ok").height == 6


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_cli_sigint_exits_cleanly(engine, library, tmp_path):
    """A real SIGINT to `oga batch` once the first part is done: exit 1, one
    readable line, the finished part in the table, no worker left behind."""
    import signal
    import subprocess
    import sys
    import time

    if engine == "dask":
        pytest.importorskip("distributed")
    lib = tmp_path / "lib"
    lib.mkdir()
    for i in range(12):
        (lib / f"p{i:02d}.cl").write_bytes((library / "yza.cl").read_bytes())
    job = tmp_path / "job.toml"
    job.write_text("cases = ['r0', 'b2']\n[config]\np0 = 3\nhorizon = 6\n")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "oga_rs.cli",
            "batch",
            str(lib),
            "--job",
            str(job),
            "--engine",
            engine,
            "--workers",
            "1",
            "-o",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    t0 = time.monotonic()
    while not list(out.glob("*/done.json")) and time.monotonic() - t0 < 60 and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, text
    assert "interrupted" in text and "Traceback" not in text
    table = pl.read_parquet(out / "batch_results.parquet")
    assert 1 <= table["part"].n_unique() < 12 and (table["status"] == "ok").all()
