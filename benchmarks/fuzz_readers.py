"""Fuzz the toolpath readers: random mutations of the dialect fixtures
(fixtures/toolpaths/dialects/), at least 1e5 inputs; the only exception a
reader may raise is ``ToolpathError`` (warnings are allowed). Any other
exception is printed with the input that caused it and the run fails.

    python benchmarks/fuzz_readers.py [N] [seed]     (default 100000, 15)
"""

from __future__ import annotations

import random
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from oga_rs.io import ToolpathError, read_toolpath  # noqa: E402

SEEDS = ROOT / "fixtures" / "toolpaths" / "dialects"
_INSERT = '0123456789.-+,/$()%;=XYZIJKRFGABCPNMST \n"#[]'
_REPLACE = "019.-,/E\nGOTCIRLEXYKR$%"
_WORDS = [
    "CIRCLE/0,0,0,0,0,1,5",
    "CYCLE/DRILL,5,MMPM,100,2",
    "CYCLE/OFF",
    "MSYS/0,0,0,1,0,0,0,1,0",
    "G2",
    "G3",
    "G93",
    "G95",
    "G91",
    "G20",
    "R5",
    "P2",
    "RAPID",
    "TOOL PATH/OP",
    "END-OF-PATH",
    "UNITS/INCHES",
    "$$",
    "$",
]


def mutate(text: str, rng: random.Random) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 5)):
        op = rng.random()
        at = rng.randrange(len(chars) + 1)
        if op < 0.25 and chars:
            del chars[min(at, len(chars) - 1)]
        elif op < 0.5:
            chars.insert(at, rng.choice(_INSERT))
        elif op < 0.65 and chars:
            chars[min(at, len(chars) - 1)] = rng.choice(_REPLACE)
        elif op < 0.8:
            chars[at:at] = list("\n" + rng.choice(_WORDS) + "\n")
        else:
            lines = "".join(chars).splitlines(keepends=True)
            if len(lines) > 1:
                i, k = rng.randrange(len(lines)), rng.randrange(len(lines))
                lines[i], lines[k] = lines[k], lines[i]
            chars = list("".join(lines))
    return "".join(chars)


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 15
    rng = random.Random(seed)
    seeds = [(p.suffix, p.read_text(encoding="utf-8-sig")) for p in sorted(SEEDS.iterdir()) if p.suffix != ".md"]
    ok = refused = 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k in range(n):
            ext, text = seeds[k % len(seeds)]
            p = Path(d) / f"fuzz{ext}"
            src = mutate(text, rng)
            p.write_text(src, encoding="utf-8")
            try:
                read_toolpath(p)
                ok += 1
            except ToolpathError:
                refused += 1
            except Exception:
                print(f"## fuzz_readers: FAILED at input {k} ({ext}, seed {seed}):")
                traceback.print_exc(file=sys.stdout)
                print("input:\n" + src)
                return 1
    dt = time.perf_counter() - t0
    print(f"## fuzz_readers: {n} mutated inputs of {len(seeds)} dialect fixtures (seed {seed}), {dt:.0f} s")
    print()
    print(f"- accepted: {ok}, refused with ToolpathError: {refused}, any other exception: 0")
    return 0


if __name__ == "__main__":
    sys.exit(main())
