"""Reading speed of the toolpath readers (issue: 35 000 blocks in about
0.5 s; arcs no more than 2x slower than straight blocks).

Writes, in a temporary folder, an APT file and a G-code file of 35 000
straight blocks, and the same number of blocks where every second one is an
arc (APT ``CIRCLE/`` + GOTO, G-code ``G2/G3`` with I/J: 30 deg fillets of
r = 5 mm, each sampled into ~14 rows at the default 1e-3 mm chordal
tolerance) and times ``read_toolpath`` (best of 5, same process, the two
files read alternately). Prints wall and CPU times, the rows produced and the
ratio arcs / lines per format; the CPU ratio is the figure (on a shared
machine the wall times carry the other jobs' load).

    python benchmarks/bench_readers.py          # BENCH_REPEATS=9 for more repeats
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from oga_rs.io import read_toolpath  # noqa: E402

N = 35_000
REPEATS = int(os.environ.get("BENCH_REPEATS", "5"))


def _apt(n: int, arcs: bool) -> str:
    out = [
        "UNITS/MM",
        "MULTAX/ON",
        "FEDRAT/MMPM,3000",
        "GOTO/0.000000,0.000000,0.000000,0.000000000,0.000000000,1.000000000",
    ]
    x = y = 0.0
    heading = 0.0
    for b in range(1, n):
        if arcs and b % 2 == 0:
            # 30 deg left turn of radius 5 about the centre to the left of the heading
            r, turn = 5.0, math.radians(30)
            cx, cy = x - r * math.sin(heading), y + r * math.cos(heading)
            heading += turn
            x, y = cx + r * math.sin(heading), cy - r * math.cos(heading)
            out.append(f"CIRCLE/{cx:.6f},{cy:.6f},0.000000,0.0000000,0.0000000,1.0000000,{r:.6f}")
        else:
            x += 2.0 * math.cos(heading)
            y += 2.0 * math.sin(heading)
        out.append(f"GOTO/{x:.6f},{y:.6f},0.000000,0.000000000,0.000000000,1.000000000")
    return "\n".join(out) + "\nFINI\n"


def _gcode(n: int, arcs: bool) -> str:
    out = ["G21 G90 G17 G94", "G1 X0.000000 Y0.000000 Z0.000000 F3000"]
    x = y = 0.0
    heading = 0.0
    for b in range(1, n):
        if arcs and b % 2 == 0:
            r, turn = 5.0, math.radians(30)
            cx, cy = x - r * math.sin(heading), y + r * math.cos(heading)
            heading += turn
            nx, ny = cx + r * math.sin(heading), cy - r * math.cos(heading)
            out.append(f"N{b} G3 X{nx:.6f} Y{ny:.6f} I{cx - x:.6f} J{cy - y:.6f}")
            x, y = nx, ny
        else:
            x += 2.0 * math.cos(heading)
            y += 2.0 * math.sin(heading)
            out.append(f"N{b} G1 X{x:.6f} Y{y:.6f}")
    return "\n".join(out) + "\nM30\n"


def _once(path: Path) -> tuple[float, float, int]:
    """(wall s, CPU s of this process, rows) of one read."""
    w0, c0 = time.perf_counter(), time.process_time()
    df = read_toolpath(path)
    return time.perf_counter() - w0, time.process_time() - c0, df.height


def _pair(lines: Path, arcs: Path) -> dict[str, tuple[float, float, int]]:
    """Best of REPEATS for each file, the two reads alternating, so that the
    load of a shared machine weighs on both alike (the ratio is the figure)."""
    best = {"lines": (math.inf, math.inf, 0), "arcs": (math.inf, math.inf, 0)}
    for _ in range(REPEATS):
        for key, path in (("lines", lines), ("arcs", arcs)):
            w, c, rows = _once(path)
            bw, bc, _ = best[key]
            best[key] = (min(bw, w), min(bc, c), rows)
    return best


def _chords_apt(rows) -> str:
    """The same path as GOTOs only: every row the arc file reads into."""
    out = ["UNITS/MM", "MULTAX/ON", "FEDRAT/MMPM,3000"]
    out += [f"GOTO/{x:.6f},{y:.6f},{z:.6f},{i:.9f},{j:.9f},{k:.9f}" for x, y, z, i, j, k in rows]
    return "\n".join(out) + "\nFINI\n"


def main() -> None:
    print(f"## bench_readers: read_toolpath on {N} blocks (best of {REPEATS}, lines and arcs alternating)")
    print()
    print(f"load average at the start: {os.getloadavg()[0]:.2f} (2 cores)")
    print()
    print(
        "| format | blocks | lines only: wall s (CPU s) | rows | half arcs: wall s (CPU s) | rows | arcs / lines, CPU (wall) |"
    )
    print("|---|---|---|---|---|---|---|")
    chords = None
    with tempfile.TemporaryDirectory() as d:
        for fmt, make, ext in (("APT", _apt, "cl"), ("G-code", _gcode, "ngc")):
            lp = Path(d) / f"lines.{ext}"
            ap = Path(d) / f"arcs.{ext}"
            lp.write_text(make(N, False))
            ap.write_text(make(N, True))
            b = _pair(lp, ap)
            (wl, cl, rl), (wa, ca, ra) = b["lines"], b["arcs"]
            print(
                f"| {fmt} | {N} | {wl:.3f} ({cl:.3f}) | {rl} | {wa:.3f} ({ca:.3f}) | {ra} | "
                f"**{ca / cl:.2f}** ({wa / wl:.2f}) |"
            )
            if fmt == "APT":
                chords = Path(d) / "chords.cl"
                chords.write_text(_chords_apt(read_toolpath(ap).select("x", "y", "z", "i", "j", "k").iter_rows()))
                c = _pair(chords, ap)
                (wc, cc, rc), (wa2, ca2, _) = c["lines"], c["arcs"]
        print()
        print(
            f"The same APT path written as {rc} GOTOs (the rows the arc file reads into): "
            f"{wc:.3f} s ({cc:.3f} s CPU), against {wa2:.3f} s ({ca2:.3f} s CPU) for the arc file: "
            f"the arcs read {cc / ca2:.1f}x faster than their chords."
        )
    print()
    print("NURBS records are refused by name (not interpreted), so no NURBS timing.")


if __name__ == "__main__":
    main()
