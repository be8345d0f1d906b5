"""Per-solve time of the jerk LP's two interior-point solvers on the same LPs
(issue 16 item 5): the banded predictor-corrector (``banded_ipm``, the
planner's) and Clarabel (general sparse conic, the reference), in one
process, with the optimum values' relative difference.

Run: ``.venv/bin/python benchmarks/bench_lp_solvers.py`` (runs the ignored
Rust benchmark ``lp_solver_speed`` with ``cargo test --release``; the LPs
are built by the planner's own row builder in ``jerk_lp``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    out = subprocess.run(
        ["cargo", "test", "--release", "--lib", "--quiet", "lp_solver_speed", "--", "--ignored", "--nocapture"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    print("\n".join(line for line in out.splitlines() if line.startswith("|")))


if __name__ == "__main__":
    main()
    sys.exit(0)
