"""CLI conventions: global options before or after the subcommand, --version,
bundled names for parts and jobs, tables that fit an 80-column terminal."""

import json

import pytest

import oga_rs
from oga_rs import cli
from oga_rs.cli import UsageError, main


@pytest.fixture(scope="module")
def short_part(tmp_path_factory):
    """The first 12 blocks of the bundled thesis-like part (a demo in a few seconds)."""
    tp = oga_rs.read_toolpath(oga_rs.data.part_path("thesis_like_yza")).head(12)
    p = tmp_path_factory.mktemp("part") / "short.cl"
    oga_rs.write_toolpath(tp, p)
    return p


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"oga-rs {oga_rs.__version__}"


@pytest.mark.parametrize("where", ["before", "after"])
def test_json_before_or_after_the_subcommand(where, tmp_path, capsys):
    out = tmp_path / "sp.parquet"
    args = ["plan", "thesis_like_yza", "-o", str(out)]  # a bundled part name, not a path
    assert main(["--json", *args] if where == "before" else [*args, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    # 836 samples at Te = 6 ms on thesis_like_yza (README: (1.11), (1.27), (2.30), thesis 852)
    assert info["samples"] == 836 and info["output"] == str(out)


def test_demo_json_after_the_subcommand(short_part, tmp_path, capsys):
    assert main(["demo", "--part", str(short_part), "--quick", "-o", str(tmp_path / "rep"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [c["case"] for c in data["cases"]] == ["r0", "OGA(a2)", "OGA(b3)", "optimise"]


def test_quiet_prints_nothing_but_errors(tmp_path, capsys):
    out = tmp_path / "sp.parquet"
    assert main(["plan", "thesis_like_yza", "-o", str(out), "--quiet"]) == 0
    assert out.exists() and capsys.readouterr().out == ""
    assert main(["-q", "plan", "thesis_like_yza", "-o", str(out)]) == 2  # exists: a usage error, still said
    assert "exists; pass --overwrite" in capsys.readouterr().out


def test_debug_after_the_subcommand_shows_the_exception(tmp_path):
    with pytest.raises(UsageError, match="part program not found: nope.cl"):
        main(["plan", "nope.cl", "-o", str(tmp_path / "x.parquet"), "--debug"])


def test_unknown_part_name_lists_the_bundled_ones(tmp_path, capsys):
    assert main(["plan", "thesis_like", "-o", str(tmp_path / "x.parquet")]) == 2
    text = capsys.readouterr().out
    assert "part program not found: thesis_like" in text and "thesis_like_yza" in text


def test_run_takes_a_bundled_job_name(capsys):
    # --print-default is not needed: an unknown name says which jobs are bundled
    assert main(["run", "no_such_job"]) == 2
    assert "job file not found: no_such_job (bundled jobs: " in capsys.readouterr().out
    assert "short_demo" in oga_rs.data.jobs()


def test_bench_outside_the_source_tree_is_one_line_and_exit_2(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_source_tree", lambda: None)
    assert main(["bench"]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and "source tree" in lines[0]


def _assert_fits(text: str, width: int, words: list[str]) -> None:
    lines = text.splitlines()
    too_long = [ln for ln in lines if len(ln) > width]
    assert not too_long, f"{len(too_long)} line(s) wider than {width}: {too_long[0]!r}"
    assert "…" not in text  # nothing truncated
    for w in words:
        assert w in text, w


@pytest.mark.parametrize("width", [80, 60])
def test_demo_table_fits_a_narrow_terminal(width, short_part, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", str(width))
    assert main(["demo", "--part", str(short_part), "--quick", "-o", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    table = out[out.index("Contour error") :]
    _assert_fits(table, width, ["r0", "OGA(a2)", "OGA(b3)", "optimise", "mean |ε_C|", "vs r0"])


def test_wide_terminal_keeps_one_row_per_case(short_part, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    assert main(["demo", "--part", str(short_part), "--quick", "-o", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    # table rows only (they start with the border; the "r0 gains: ..." line after the table does not)
    rows = [
        ln
        for ln in out.splitlines()
        if ln.startswith(("│", "┃")) and ln.lstrip("│┃ ").startswith(("r0 ", "OGA(a2)", "OGA(b3)", "optimise"))
    ]
    assert len(rows) == 4


def test_simulate_table_fits_80_columns(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    args = ["simulate", str(cli.DEMO_SETPOINTS), "-o", str(tmp_path / "r.parquet"), "--kp", "Y=1.2", "--kf", "Y=0.9"]
    assert main(args) == 0
    _assert_fits(capsys.readouterr().out, 80, ["Y", "Z", "A", "V/Vmax"])


def test_vs_r0_and_vs_initial_share_one_sign():
    # A case 6.2 % below both r0 and its initial gains reads the same in both rows
    # (the demo showed "+6.2 %" beside "-6.2 %" for one improvement); the rows keep
    # the thesis's improvement 1 - eps/eps_r0.
    mean, r0, initial = 3.536, 3.771, 3.771
    improvement = 1.0 - mean / r0
    assert cli._vs_r0_cell(improvement) == cli._vs_initial_cell(mean / initial - 1.0) == "-6.2 %"
    assert cli._vs_r0_cell(1.0 - 4.2325 / 3.7712) == "+12.2 %"  # worse than r0: positive
    assert cli._vs_r0_cell(None) == "-" and cli._vs_r0_cell(0.0) == "+0.0 %"
