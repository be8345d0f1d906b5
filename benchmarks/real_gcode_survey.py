"""Third-party G-code programs through the reader, checked against LinuxCNC's interpreter.

Not a test: the programs are other people's files and are not in the
repository. Point it at a folder of them, e.g. LinuxCNC's own ``nc_files``
and its 5-axis demos (``configs/sim/axis/vismach/5axis/*/demos``):

    python benchmarks/real_gcode_survey.py DIR [DIR ...] [--out FILE.md]

Each ``.ngc``/``.nc`` file is read with
:func:`oga_rs.io.gcode.read_gcode_joints` (tilt axis B when the file name
says ``bc``/``xyzab``-free B words, else A) and run through ``rs274``
(:mod:`benchmarks.rs274_oracle`), both starting at the origin. Outcome per file:

* **read, agrees**: every canonical move is followed (end points, feeds, arcs);
* **read, DISAGREES**: the reader accepted the file but its rows differ from
  the oracle's moves — a misread, the outcome that must not occur;
* **refused**: the reader raised ``ToolpathError`` (the message and line are listed);
* LinuxCNC's 5-axis demos switch kinematics with the remapped codes M428-M430
  (configuration, no motion): the oracle runs on a copy without those lines;
* **oracle refused**: rs274 itself stopped on an error (the file needs a
  configuration, a subroutine path or a remap the stand-alone interpreter
  does not have); the reader's outcome is still listed.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import rs274_oracle  # noqa: E402
from oga_rs.io import ToolpathError, ToolpathWarning, read_gcode_joints  # noqa: E402

#: rs274 starts from the machine origin; the reader is given the same start so
#: that a first block programming only some axes (e.g. ``G0 Z2``) compares
#: (without ``start`` the reader back-fills them from the first block that has
#: them and warns).
START = (0.0, 0.0, 0.0)
#: The kinematics-switching remaps of LinuxCNC's 5-axis sim configurations.
REMAP = re.compile(r"(?im)^\s*M4(28|29|30)\b.*$")


def survey(files: list[Path]) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for f in files:
            tilt = "B" if "bc" in f.stem.lower() else "A"
            row: dict = {"file": f, "tilt": tilt}
            t = time.perf_counter()
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", ToolpathWarning)
                    j = read_gcode_joints(f, tilt_axis=tilt, start=START)
                row["ours"] = "read"
                row["rows"] = j.height
                row["warnings"] = len(caught)
            except ToolpathError as e:
                row["ours"] = "refused"
                row["message"] = str(e).splitlines()[0]
                j = None
            except Exception as e:  # anything else is a reader defect: report it loudly
                row["ours"] = f"CRASH {type(e).__name__}"
                row["message"] = str(e).splitlines()[0] if str(e) else ""
                j = None
            row["read_s"] = time.perf_counter() - t
            oracle = rs274_oracle.run(f, work)
            if oracle.error and REMAP.search(oracle.error):
                # M428-M430 switch the LinuxCNC sim's kinematics (TCP on/off): configuration
                # remaps that move nothing and that the stand-alone interpreter does not have
                bare = work / f"noremap_{f.name}"
                bare.write_text(REMAP.sub("", f.read_text(errors="replace")))
                oracle = rs274_oracle.run(bare, work)
                row["oracle_note"] = "oracle run without the M428-M430 remap lines"
            row["oracle_moves"] = len(oracle.moves)
            row["oracle_error"] = oracle.error
            if j is not None and oracle.error is None:
                diff = rs274_oracle.disagreements(oracle.moves, j, tilt)
                row["verdict"] = "read, agrees" if not diff else "read, DISAGREES"
                row["diff"] = diff[:3]
            elif j is not None:
                row["verdict"] = "read (oracle refused)"
            elif oracle.error is None:
                row["verdict"] = "refused (oracle reads it)"
            else:
                row["verdict"] = "refused (oracle refused too)"
            rows.append(row)
            print(f"{row['verdict']:28s} {f.name}: {row.get('message') or row.get('diff') or ''}", flush=True)
    return rows


def table(rows: list[dict], roots: list[Path]) -> list[str]:
    def name(f: Path) -> str:
        for r in roots:
            if f.is_relative_to(r):
                return str(f.relative_to(r))
        return f.name

    counts = Counter(r["verdict"] for r in rows)
    out = [
        "# Third-party G-code through the reader, against LinuxCNC's rs274 (benchmarks/real_gcode_survey.py)",
        "",
        f"{len(rows)} programs; " + ", ".join(f"{v}: {n}" for v, n in sorted(counts.items())),
        "",
        "| program | outcome | rows | oracle moves | reader's message / first disagreements / oracle's error |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["verdict"], str(r["file"]))):
        note = r.get("message") or "; ".join(r.get("diff", [])) or (r["oracle_error"] or "")
        note = note.replace(str(r["file"]), name(r["file"]))
        if r.get("oracle_note"):
            note = f"{note}; {r['oracle_note']}" if note else r["oracle_note"]
        if r["verdict"].startswith("read (oracle") and r["oracle_error"]:
            note = f"oracle: {r['oracle_error']}"
        elif r["verdict"] == "refused (oracle refused too)":
            note = f"{r.get('message', '')} — oracle: {r['oracle_error']}"
        out.append(
            f"| {name(r['file'])} | {r['verdict']} | {r.get('rows', '—')} | {r['oracle_moves']} | {note.replace('|', '/')} |"
        )
    return out + [""]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the table here (Markdown)")
    args = ap.parse_args(argv)
    if not rs274_oracle.available():
        print("rs274 (Debian linuxcnc-uspace) is not installed", file=sys.stderr)
        return 2
    roots = [d.resolve() for d in args.dirs]
    files = sorted({p.resolve() for d in roots for p in d.rglob("*") if p.suffix.lower() in (".ngc", ".nc")})
    text = "\n".join(table(survey(files), roots))
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
