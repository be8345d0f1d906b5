"""A contour error the cutter can produce (thesis §1.3, (1.1), (1.9), (1.18)-(1.21),
(3.4)): a ball tool's surface is within the displacement of its centre
C_B = C_L + r·u from the reference tool's, so |ε_C| above that displacement is
an estimation artefact (corners, exact stops): flagged, counted, and counted
as the bound by the summary and the searches."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oga_rs import Machine, Tool, contour_summary, plan, read_toolpath
from oga_rs.contour import contour_error, contour_error_cl

TOL_MM = 1e-3  # CUTTER_BOUND_TOLERANCE (rust/src/contour/cutter_bound.rs)
R = 5.0


def _corner_path(corners: np.ndarray, tilt_deg: float, step: float = 0.04, stop: int = 5) -> np.ndarray:
    """(N, 6) reference: C_L along the polyline `corners` (z = 0) from rest to
    rest on every leg (quintic in time), `stop` standstill samples at every
    corner, fixed tool axis tilted by `tilt_deg` about y (a 3+2 cut)."""
    t = np.radians(tilt_deg)
    u = np.array([np.sin(t), 0.0, np.cos(t)])
    pts = []
    for a, b in zip(corners[:-1], corners[1:]):
        n = max(int(np.linalg.norm(b - a) / step), 8)
        tau = np.arange(n) / n
        lam = tau**3 * (10 - 15 * tau + 6 * tau * tau)
        pts.append(a + lam[:, None] * (b - a))
        pts.append(np.repeat(b[None, :], stop, axis=0))
    cl = np.vstack(pts)
    cl = np.column_stack([cl, np.zeros(len(cl))])
    return np.hstack([cl, np.tile(u, (len(cl), 1))])


def _centre_distance(ref: np.ndarray, act: np.ndarray) -> np.ndarray:
    """Distance of each actual ball centre from the whole reference
    ball-centre polyline (brute force)."""
    cb = ref[:, :3] + R * ref[:, 3:]
    keep = np.r_[True, np.linalg.norm(np.diff(cb, axis=0), axis=1) > 1e-9]
    cb = cb[keep]
    a, d = cb[:-1], np.diff(cb, axis=0)
    dd = np.maximum((d * d).sum(1), 1e-300)
    p = act[:, :3] + R * act[:, 3:]
    out = np.empty(len(p))
    for k, x in enumerate(p):
        lam = np.clip(((x - a) * d).sum(1) / dd, 0, 1)
        out[k] = np.sqrt(((a + lam[:, None] * d - x) ** 2).sum(1)).min()
    return out


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_corners=st.integers(2, 4),
    tilt=st.floats(0.0, 15.0),
    lag=st.integers(1, 6),
)
def test_bound_on_random_paths_with_corners(seed: int, n_corners: int, tilt: float, lag: int) -> None:
    rng = np.random.default_rng(seed)
    # legs of 3..8 mm turning by 40..150° at each corner
    p = [np.zeros(2)]
    heading = rng.uniform(0, 2 * np.pi)
    for _ in range(n_corners + 1):
        p.append(p[-1] + rng.uniform(3.0, 8.0) * np.array([np.cos(heading), np.sin(heading)]))
        heading += np.radians(rng.uniform(40, 150)) * rng.choice([-1.0, 1.0])
    ref = _corner_path(np.array(p), tilt)
    # the actual tool lags behind by `lag` samples and is off by a few µm
    act = np.vstack([np.repeat(ref[:1], lag, axis=0), ref[:-lag]])
    act[:, 2] += 2e-3 * np.sin(np.arange(len(act)) / 7.0)
    df = contour_error_cl(
        ref, act, Tool.ball(R), tilt_deg=tilt, drop_standstill=True, window_back=400, window_ahead=400
    )
    bound = df["cutter_bound"].to_numpy()
    eps = df["eps_c"].to_numpy()
    # the bound is a distance to the reference ball-centre path: never below the true displacement
    d = _centre_distance(ref, act)
    assert np.all(bound - TOL_MM >= d - 1e-9)
    # every sample the summary counts is within what the cutter can produce
    counted = np.where(df["flagged"].to_numpy(), np.copysign(bound, eps), eps)
    assert np.all(np.abs(counted) <= bound + 1e-12)
    # flags only next to the corners (within 2 r of a corner)
    corners = np.array(p[1:-1])
    fl = df["flagged"].to_numpy()
    if fl.any():
        dc = np.min(np.linalg.norm(act[fl, None, :2] - corners[None, :, :], axis=2), axis=1)
        assert np.all(dc <= 2 * R), dc.max()
    s = contour_summary(df)
    assert s["n_flagged"] == int(fl.sum())
    assert s["max_abs_um"] <= np.nanmax(bound) * 1e3 + 1e-9


def test_bundled_part_unchanged_without_corners() -> None:
    # thesis-like Y-Z-A part (App. B): no corner, nothing flagged, the summary
    # of (3.4) is the plain mean of |ε_C|.
    m = Machine.mikron_ucp710()
    tp = read_toolpath("fixtures/parts/thesis_like_yza.cl")
    sp = plan(m, tp, feed=3.0, method="fir")
    resp = sp.with_columns(
        pl.col("Y").shift(4).fill_null(strategy="backward"), pl.col("Z").shift(3).fill_null(strategy="backward")
    )
    df = contour_error(m, sp, resp, tool=Tool.ball(5.0), tilt_deg=5.0)
    assert int(df["flagged"].sum()) == 0 and bool(df["cutting"].all())
    s = contour_summary(df)
    assert s["n_flagged"] == 0 and s["n_non_cutting"] == 0
    assert s["mean_abs_um"] == pytest.approx(np.abs(df["eps_c"].to_numpy()).mean() * 1e3, abs=1e-6 * 1e3)


def test_corner_part_flags_are_counted() -> None:
    # the corner part (four 90° corners, exact stops, tilt 10°): the estimate
    # jumps at the stops; those samples are flagged and counted as their bound.
    m = Machine.mikron_ucp710()
    tp = read_toolpath("fixtures/toolpaths/corner_part.cl")
    sp = plan(m, tp, feed=2.0, method="fir")
    resp = sp.with_columns(
        pl.col("X").shift(3).fill_null(strategy="backward"), pl.col("Y").shift(3).fill_null(strategy="backward")
    )
    df = contour_error(m, sp, resp, tool=Tool.ball(5.0), tilt_deg=10.0)
    s = contour_summary(df)
    raw = np.abs(df["eps_c"].to_numpy())
    bound = df["cutter_bound"].to_numpy()
    assert s["n_flagged"] == int((raw > bound).sum())
    assert s["max_abs_um"] <= bound.max() * 1e3 + 1e-9


def test_search_objective_leaves_out_non_cutting_samples() -> None:
    # (3.4) over the cutting samples: the search's core objective (mean over
    # all N samples, non-cutting ones counting 0) is the summary's mean over
    # the N_cut cutting samples times N_cut / N, with the same gains. The middle
    # third of the setpoints is marked "rapid" (non-cutting).
    from oga_rs.search import best_fixed

    m = Machine.mikron_ucp710()
    tp = read_toolpath("fixtures/parts/thesis_like_yza.cl").head(40)
    sp = plan(m, tp, feed=3.0)
    n = sp.height
    k = np.arange(n)
    sp = sp.with_columns(motion=pl.Series(np.where((k > n // 3) & (k < 2 * n // 3), "rapid", "feed")))
    n_cut = int((sp["motion"] == "feed").sum())
    r = best_fixed(m, sp, axes=("Y",))
    assert r.metrics["n_non_cutting"] == n - n_cut > 0
    assert r.counts["core_metric_um"] == pytest.approx(r.metrics["mean_abs_um"] * n_cut / n, rel=1e-9)
    # without the motion column every sample counts, in both
    r_all = best_fixed(m, sp.drop("motion"), axes=("Y",))
    assert r_all.metrics["n_non_cutting"] == 0
    assert r_all.counts["core_metric_um"] == pytest.approx(r_all.metrics["mean_abs_um"], rel=1e-9)
    assert r_all.counts["core_metric_um"] > r.counts["core_metric_um"] * 1.2


def _quintic_leg(a: np.ndarray, b: np.ndarray, step: float = 0.04) -> np.ndarray:
    n = max(int(np.linalg.norm(b - a) / step), 8)
    tau = np.arange(n) / n
    return a + (tau**3 * (10 - 15 * tau + 6 * tau * tau))[:, None] * (b - a)


def _approach_then_cut(approach: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) reference with a 20° lead about y: an approach to the origin, a
    stop, then a 30 mm straight cut along x (each leg quintic in time, the
    stops merged); and the samples of the cut (z = 0, after the approach).
    ``approach``: "plunge" (5 mm along −u, the feed on the tool axis) or
    "side" (from (−5, 0, 5): a 45° corner at the stop)."""
    t = np.radians(20.0)
    u = np.array([np.sin(t), 0.0, np.cos(t)])
    p0, p1 = np.zeros(3), np.array([30.0, 0.0, 0.0])
    top = p0 + 5.0 * u if approach == "plunge" else np.array([-5.0, 0.0, 5.0])
    cl = np.vstack([_quintic_leg(top, p0), _quintic_leg(p0, p1), p1[None, :]])
    keep = np.r_[True, np.linalg.norm(np.diff(cl, axis=0), axis=1) > 1e-5]
    cl = cl[keep]
    cut = np.abs(cl[:, 2]) < 1e-12
    return np.hstack([cl, np.tile(u, (len(cl), 1))]), cut


@pytest.mark.parametrize(("approach", "mask"), [("plunge", False), ("plunge", True), ("side", False), ("side", True)])
def test_exact_estimator_restarts_after_approaches_and_corners(approach: str, mask: bool) -> None:
    # On a straight C_L line with a constant tool axis the C_C path is a line
    # parallel to it: its tangent is the C_L feed, so the exact estimator must
    # give the (1.10) contact there ((1.10), (1.16); thesis §1.3.2). Before the
    # restart, a plunge along u raised "no normal" (the normal of (1.16) is the
    # part of u across f), a plunge marked non-cutting put ε_C 1.0 µm off and a
    # 45° corner 3.2 µm off over the first 4.3 mm of the cut.
    ref, cut = _approach_then_cut(approach)
    act = ref.copy()
    act[:, 2] += 2e-3 * np.sin(np.arange(len(act)) / 7.0)
    eps = {}
    for est in ("exact", "thesis"):
        df = contour_error_cl(
            ref,
            act,
            Tool.ball(R),
            tilt_deg=20.0,
            estimator=est,
            cutting=cut if mask else None,
            window_back=400,
            window_ahead=400,
        )
        eps[est] = df["eps_c"].to_numpy()
        self_eps = contour_error_cl(ref, ref, Tool.ball(R), tilt_deg=20.0, estimator=est)["eps_c"].to_numpy()
        assert np.abs(self_eps).max() < 1e-9
    assert np.isfinite(eps["exact"][cut]).all()
    assert np.abs(eps["exact"] - eps["thesis"])[cut].max() < 1e-7
