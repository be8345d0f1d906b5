"""Reports: every PNG of write_report exists and is a PNG, index.html embeds
each one as a data URI, and the page loads in a headless browser (if any)."""

import base64
import re
import shutil
import subprocess

import pytest

import oga_rs
from oga_rs import search
from oga_rs.cli import DEMO_PART

pytest.importorskip("matplotlib")
from oga_rs.report import figure_names, load_results, write_report  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def cases(machine):
    sp = oga_rs.plan(machine, oga_rs.read_toolpath(DEMO_PART).head(12))
    r0 = search.fixed(machine, sp)
    a2 = search.oga_a(machine, sp, gains="kf", config=search.OgaConfig(p0=3))
    b4 = search.oga_b(machine, sp, gains="global", config=search.OgaConfig(p0=3, horizon=6))
    return {"r0": r0, "OGA(a2)": a2, "OGA(b4)": b4}


@pytest.fixture(scope="module")
def report(cases, machine, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    index = write_report(cases, out, machine, dpi=60)
    return out, index


def test_every_png_is_written_and_valid(report, cases):
    out, index = report
    assert index == out / "index.html"
    names = figure_names(cases)
    assert len(names) == 4 + 4 * len(cases)
    for n in names:
        data = (out / n).read_bytes()
        assert data[:8] == PNG_MAGIC, n
        assert len(data) > 2000, n


def test_index_embeds_each_png_as_data_uri(report, cases):
    out, index = report
    page = index.read_text(encoding="utf-8")
    imgs = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)" alt="([^"]+)"', page)
    assert sorted(alt for _, alt in imgs) == sorted(figure_names(cases))
    for b64, alt in imgs:
        assert base64.b64decode(b64) == (out / alt).read_bytes()
    assert "<table" in page and "OGA(b4)" in page and "mean |ε_C| µm" in page
    # self-contained: no external resource
    assert not re.search(r'(src|href)="(?!data:)', page)


def test_refuses_to_overwrite(cases, machine, tmp_path):
    one = {"r0": cases["r0"]}
    write_report(one, tmp_path, machine, dpi=40)
    before = (tmp_path / "index.html").read_bytes()
    with pytest.raises(FileExistsError, match="overwrite"):
        write_report(one, tmp_path, machine)
    assert (tmp_path / "index.html").read_bytes() == before
    assert write_report(one, tmp_path, machine, overwrite=True, dpi=40).exists()


def test_other_files_are_kept(cases, machine, tmp_path):
    (tmp_path / "mine.txt").write_text("keep")
    write_report(cases["r0"], tmp_path, machine, dpi=40)
    assert (tmp_path / "mine.txt").read_text() == "keep"


def test_load_results_from_folders(cases, tmp_path):
    for name, res in cases.items():
        res.save(tmp_path / "demo" / name.replace("(", "_").replace(")", ""))
    loaded = load_results(tmp_path / "demo")
    assert list(loaded)[0] == "r0" and set(loaded) == {"r0", "OGA_a2", "OGA_b4"}
    one = load_results(tmp_path / "demo" / "OGA_a2")
    assert list(one) == ["OGA_a2"]
    assert one["OGA_a2"].counts["horizon_starts"] == cases["OGA(a2)"].counts["horizon_starts"]
    with pytest.raises(FileNotFoundError):
        load_results(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no saved result"):
        load_results(tmp_path / "empty")


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(
    _chromium() is None, reason="no chromium binary on PATH (Debian package `chromium`); browser check skipped"
)
def test_page_loads_in_headless_browser(report, cases, tmp_path):
    """Chromium renders the page; a script marks every <img> that decoded
    (complete with a natural width), and the dumped DOM must show them all."""
    out, index = report
    page = index.read_text(encoding="utf-8")
    probe = (
        "<script>window.addEventListener('load',function(){var n=0,im=document.images;"
        "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){n++;}}"
        "document.body.setAttribute('data-loaded',n+'/'+im.length);});</script></body>"
    )
    probed = tmp_path / "probe.html"
    probed.write_text(page.replace("</body>", probe), encoding="utf-8")
    cmd = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=10000",
        "--dump-dom",
        probed.as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    n = len(figure_names(cases))
    m = re.search(r'data-loaded="(\d+)/(\d+)"', proc.stdout)
    assert m, proc.stdout[:500]
    assert (int(m.group(1)), int(m.group(2))) == (n, n)
