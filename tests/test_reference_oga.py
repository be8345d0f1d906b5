"""Cross-check of the searches against the independent plain Python/NumPy
OGA(b2) of benchmarks/reference_oga_b.py (issue 6): same algorithm — fixed
horizon N, first-step candidates W_a (2.60) held over the horizon (2.61),
receding by one sample, cost (2.24), constraints (2.29)-(2.38) with the
relative rule, ties to the smallest change — must give the same gain schedule."""

import sys
from pathlib import Path

import numpy as np
import pytest

import oga_rs
from oga_rs import search

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.reference_oga_b import from_setpoints, gain_offsets, oga_b2  # noqa: E402

PART = ROOT / "fixtures" / "parts" / "thesis_like_yza.cl"
TOOL = oga_rs.Tool.ball(5.0)


@pytest.fixture(scope="module")
def short(machine):
    """60 samples at Te = 6 ms from rest into the first curved portions of the
    thesis-like part (blocks 6..29): the contour error is not zero, so the
    schedule has something to do."""
    tp = oga_rs.read_toolpath(PART).slice(6, 24)
    return oga_rs.plan(machine, tp, feed=3.0).head(60)


def test_offsets_follow_fig_2_18():
    """(2.51), (2.56)-(2.58), Fig 2.18 (p0 = 5, T0 = 1): K^k = K^min, K^max − δ, K^max."""
    d = 0.5
    np.testing.assert_allclose(gain_offsets(1.0, 1.0, 3.0, 5, 1.0), [0, d, 2 * d, 3 * d, 4 * d], atol=1e-12)
    np.testing.assert_allclose(gain_offsets(3.0 - d, 1.0, 3.0, 5, 1.0), [-3 * d, -2 * d, -d, 0, d], atol=1e-12)
    np.testing.assert_allclose(gain_offsets(3.0, 1.0, 3.0, 5, 1.0), [-4 * d, -3 * d, -2 * d, -d, 0], atol=1e-12)


def test_numpy_contour_error_equals_the_metric(machine, short):
    """ε_C of (1.9), (1.16)-(1.21) evaluated in NumPy on a simulated response
    equals the core's `contour_error` (the metric (3.4) the searches report)."""
    r = search.fixed(machine, short, tool=TOOL)
    q, contour = from_setpoints(machine, short, TOOL)
    qa = q.copy()
    for a in r.config["kp"]:
        qa[:, oga_rs.AXES.index(a)] = r.response[a].to_numpy()
    k = np.arange(1, len(q))
    eps = contour.eps(k, qa[None, 1:])[0]
    core = r.contour["eps_c"].to_numpy()[1:]
    assert np.abs(core).max() > 1e-4  # the case is not trivially zero
    np.testing.assert_allclose(eps, core, rtol=0, atol=1e-12)


# These 60 samples end worse than the initial gains (+146 % at λ^F = 0, +26 % at 0.01):
# the search says so with WorseThanInitialWarning; this test compares schedules only.
@pytest.mark.filterwarnings("ignore::oga_rs.search.WorseThanInitialWarning")
@pytest.mark.parametrize("lambda_f", [0.0, 0.01])
def test_numpy_oga_b2_gives_the_core_schedule(machine, short, lambda_f):
    """OGA(b2), p0 = 3, T0 = 0.1, N = 8, λ^F of (2.24): the NumPy reference and
    `oga_rs.search.oga_b` choose exactly the same K^F at every sample."""
    cfg = search.OgaConfig(p0=3, t0=0.1, horizon=8, lambda_f=lambda_f)
    core = search.oga_b(machine, short, gains="kf", tool=TOOL, config=cfg)
    q, contour = from_setpoints(machine, short, TOOL)
    axes = core.config["axes"]
    ref = oga_b2(
        machine,
        q,
        contour,
        axes,
        core.config["initial_kp"],
        core.config["initial_kf"],
        p0=3,
        t0=0.1,
        horizon=8,
        lambda_f=lambda_f,
    )
    varied = 0
    for a in axes:
        kf = core.schedule[f"kf_{a}"].to_numpy()
        np.testing.assert_array_equal(ref.kf[a], kf, err_msg=f"K^F schedule of axis {a}")
        np.testing.assert_allclose(ref.x[a], core.response[a].to_numpy(), rtol=0, atol=1e-12)
        varied += np.unique(kf).size > 2
    assert varied >= 1  # not vacuous: gains change
    assert ref.decisions == core.counts["decisions"] == len(q) - 1
    # The relative constraint rule is exercised: holding is infeasible at some instants (stick-slip).
    assert ref.infeasible_hold_instants == core.counts["infeasible_hold_instants"] > 0
    assert ref.total_cost == pytest.approx(core.counts["total_cost"], rel=1e-9)
