"""oga_rs.data: the bundled machine, parts (CL + CC), jobs and setpoints, read as package data.

The listings must follow the files of fixtures/ (the source of truth) without
a hard-coded list, and the paths must be readable and identical to them.
"""

from pathlib import Path

import pytest

import oga_rs
from conftest import FIXTURES
from oga_rs import data


def _stems(folder: str, pattern: str, suffix: str) -> list[str]:
    return sorted(p.name[: -len(suffix)] for p in (FIXTURES / folder).glob(pattern))


def test_listings_follow_the_fixture_folders():
    assert data.parts() == _stems("parts", "*.cl", ".cl")
    assert data.machines() == _stems("machines", "*.toml", ".toml")
    assert data.jobs() == _stems("jobs", "*.toml", ".toml")
    assert data.setpoints() == _stems("setpoints", "*.parquet", ".parquet")
    # the three parts of fixtures/parts/README.md and the thesis machine are there
    assert {"thesis_like_yza", "thesis_like_yz_3axis", "freeform_5axis"} <= set(data.parts())
    assert "mikron_ucp710" in data.machines() and "short_demo" in data.jobs()


@pytest.mark.parametrize("name", data.parts())
def test_part_paths_are_the_fixture_files(name):
    cl, cc = data.part_path(name), data.part_path(name, kind="cc")
    assert cl.read_bytes() == (FIXTURES / "parts" / f"{name}.cl").read_bytes()
    assert cc.read_bytes() == (FIXTURES / "parts" / f"{name}_cc.csv").read_bytes()
    assert data.part_path(f"{name}.cl") == cl
    # the package copy is read like any part program (APT/CL, Ch.1 §2.4: C_L and u per block)
    assert oga_rs.read_toolpath(cl).height > 0


def test_bundled_machine_equals_the_compiled_in_one():
    """The shipped TOML is the one the Rust core compiles in (Table 2.2, 3.1, 3.3, A.1 values)."""
    m = oga_rs.Machine.from_toml(data.machine_path("mikron_ucp710"))
    ref = oga_rs.Machine.mikron_ucp710()
    assert m._core.to_toml_str() == ref._core.to_toml_str()
    assert m.te == ref.te == 0.006


def test_unknown_names_list_what_is_bundled():
    with pytest.raises(FileNotFoundError, match=r"no bundled part named 'nope'.*thesis_like_yza"):
        data.part_path("nope")
    with pytest.raises(FileNotFoundError, match=r"no bundled machine named 'dmg'.*mikron_ucp710"):
        data.machine_path("dmg")
    with pytest.raises(ValueError, match="kind must be 'cl' or 'cc'"):
        data.part_path("thesis_like_yza", kind="nc")


def test_resolve_prefers_an_existing_file_then_a_bundled_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert data.resolve_part("thesis_like_yza") == data.part_path("thesis_like_yza")
    own = tmp_path / "thesis_like_yza.cl"
    own.write_text("")
    assert data.resolve_part("thesis_like_yza.cl") == Path("thesis_like_yza.cl")
    with pytest.raises(FileNotFoundError, match=r"part program not found: sub/missing.cl .*bundled: "):
        data.resolve_part("sub/missing.cl")
    assert data.resolve_machine("mikron_ucp710") == data.machine_path("mikron_ucp710")


def test_bundled_job_reads_the_bundled_part():
    from oga_rs.job import load_job

    job = load_job(data.job_path("short_demo"))
    assert job.part.resolve() == data.part_path("thesis_like_yza").resolve()
    assert data.setpoints_path().name == "demo_yza.parquet"
