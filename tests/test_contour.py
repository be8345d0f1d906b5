"""Contour error estimation, thesis §1.3: (1.1)–(1.26), (2.21)–(2.22), (3.4), Fig 1.15, 1.17, 1.20.

Paths are generated in the CAM direction: from contact points C_C, surface
normals n and feeds f, the tool axis u by the tilt/yaw rotations (Fig 1.5,
(1.16)) and C_L by (1.1)–(1.4). The estimators only ever see (C_L, u).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import oga_rs
from oga_rs import Tool, contour_summary
from oga_rs.contour import ContourReference, contour_error_cl, reference_contacts

TILT = 5.0


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def cam(tool: Tool, cc, n, f, tilt_deg=TILT, yaw_deg=0.0):
    """(N, 6) [C_L, u] from contact points, normals, feeds: u = cos θt n + sin θt m,
    m = cos θn f + sin θn (n ∧ f) ((1.12), (1.16)); C_L from (1.1)/(1.2)/(1.4)."""
    t, y = np.radians(tilt_deg), np.radians(yaw_deg)
    m = np.cos(y) * f + np.sin(y) * np.cross(n, f)
    u = np.cos(t) * n + np.sin(t) * m
    u = _unit(u)
    if tool.kind == "ball":
        cl = cc + tool.r * (n - u)
    else:
        v = _unit(n - np.sum(n * u, axis=1, keepdims=True) * u)  # (1.3)
        rr = tool.r if tool.kind == "toric" else 0.0
        cl = cc + rr * (n - u) + (tool.R - rr) * v
    return np.hstack([cl, u])


def line(nk=60, h=0.3):
    s = h * np.arange(nk)
    cc = np.stack([np.full(nk, 1.0), 2.0 + s, np.full(nk, -3.0)], axis=1)
    n = np.tile([0.0, 0.0, 1.0], (nk, 1))
    f = np.tile([0.0, 1.0, 0.0], (nk, 1))
    return cc, n, f


def circle(nk, rho, dphi, pitch=0.0):
    """Circle (pitch = 0) or helix about z, n radially outward (convex)."""
    a = dphi * np.arange(nk)
    cc = np.stack([rho * np.cos(a), rho * np.sin(a), pitch * a], axis=1)
    n = np.stack([np.cos(a), np.sin(a), 0 * a], axis=1)
    f = _unit(np.stack([-rho * np.sin(a), rho * np.cos(a), np.full(nk, pitch)], axis=1))
    return cc, n, f


def thesis_like_yz(h=0.02):
    """Profile like the thesis part in the y–z plane: straight portions and curved
    ones up to κ = 0.08 mm⁻¹ (and −0.06), curvature ramps smooth (quintic)."""
    pieces = [(15, 0.0), (6, 0.08), (8, 0.08), (6, 0.0), (10, 0.0), (6, -0.06), (8, -0.06), (6, 0.0), (15, 0.0)]
    total = sum(p[0] for p in pieces)
    sub = 20
    s = np.arange(int(total / h) * sub + 1) * (h / sub)
    kap = np.zeros_like(s)
    s0, k0 = 0.0, 0.0
    for length, k1 in pieces:
        x = np.clip((s - s0) / length, 0, 1)
        w = x**3 * (10 - 15 * x + 6 * x * x)
        sel = (s >= s0) & (s <= s0 + length)
        kap[sel] = (k0 + (k1 - k0) * w)[sel]
        s0, k0 = s0 + length, k1
    ds = h / sub

    def cumtrapz(g):
        return np.concatenate([[0.0], np.cumsum((g[1:] + g[:-1]) * ds / 2)])

    phi = cumtrapz(kap)
    y, z = cumtrapz(np.cos(phi)), cumtrapz(np.sin(phi))
    idx = np.arange(0, len(s) - 1, sub)
    phi, y, z, kap = phi[idx], y[idx], z[idx], kap[idx]
    zero = np.zeros_like(y)
    cc = np.stack([zero, y, z], axis=1)
    f = np.stack([zero, np.cos(phi), np.sin(phi)], axis=1)
    n = np.stack([zero, -np.sin(phi), np.cos(phi)], axis=1)
    return cc, n, f, kap


def shifted(path, lag):
    idx = np.maximum(np.arange(len(path)) - lag, 0)
    return path[idx]


def brute_force(points, poly):
    """Distance from each point to the polyline (every segment, clamped)."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    w = points[:, None, :] - a[None, :, :]
    lam = np.clip(np.sum(w * d, axis=2) / np.sum(d * d, axis=1), 0, 1)
    e = w - lam[..., None] * d
    return np.sqrt(np.min(np.sum(e * e, axis=2), axis=1))


TOOLS = [Tool.ball(5.0), Tool.toric(6.0, 2.0), Tool.flat(4.0)]


# ------------------------------------------------------------ exact answers
@pytest.mark.parametrize("estimator", ["exact", "thesis"])
@pytest.mark.parametrize("tool", TOOLS, ids=lambda t: t.kind)
@pytest.mark.parametrize("delta", [0.012, -0.03])
def test_straight_line_known_offset_eq_1_18_to_1_21(tool, estimator, delta):
    cc, n, f = line()
    ref = cam(tool, cc, n, f)
    act = shifted(cam(tool, cc + delta * n, n, f), 4)  # offset along n, 4-sample lag
    df = contour_error_cl(ref, act, tool, TILT, 0.0, estimator)
    assert df.columns[:8] == ["eps_c", "eps_l", "eps_u", "e_t", "cc_x", "cc_y", "cc_z", "segment"]
    np.testing.assert_allclose(df["eps_c"].to_numpy(), delta, atol=1e-9)  # + under-cut, − over-cut (1.21)
    np.testing.assert_allclose(df["eps_l"].to_numpy(), abs(delta), atol=1e-9)  # (1.6)
    np.testing.assert_allclose(df["eps_u"].to_numpy(), 0.0, atol=1e-6)  # (1.8)
    et = df["e_t"].to_numpy()  # (1.5): 4 samples of 0.3 mm plus the offset
    np.testing.assert_allclose(et[10:], np.hypot(1.2, delta), atol=1e-9)


@pytest.mark.parametrize("pitch", [0.0, 1.5], ids=["circle", "helix"])
@pytest.mark.parametrize("estimator", ["exact", "thesis"])
def test_circle_and_helix_radial_error(pitch, estimator):
    """Radial error δ of the contact point: outward → region III at the vertex,
    ε = +δ (1.20); inward → the perpendicular to a chord (1.18)/(1.19), −."""
    tool = Tool.ball(5.0)
    rho, dphi, nk = 25.0, 0.004, 500
    cc, n, f = circle(nk, rho, dphi, pitch)
    ref = cam(tool, cc, n, f)
    rc = reference_contacts(ref, tool, TILT, 0.0, estimator)
    rcc = rc.select(["cc_x", "cc_y", "cc_z"]).to_numpy()
    for delta in (0.02, -0.02):
        cca, na, fa = circle(nk, rho + delta, dphi, pitch)
        act = cam(tool, cca, na, fa)
        df = contour_error_cl(ref, act, tool, TILT, 0.0, estimator)
        eps = df["eps_c"].to_numpy()[5:-2]
        assert np.all(np.sign(eps) == np.sign(delta))
        if delta > 0:
            # exact: the actual path's (1.10) feed is turned by the reference's correction,
            # which is exact on the reference itself and off by ~1e-7 mm on a path of
            # another radius; (1.10) misplaces both contact points by its r·κ·sin θt bias
            np.testing.assert_allclose(eps, delta, atol=2e-7 if estimator == "exact" else 5e-6)
        # exact answer relative to the estimated polyline: brute force distance
        acc = df.select(["cc_x", "cc_y", "cc_z"]).to_numpy()
        np.testing.assert_allclose(np.abs(df["eps_c"].to_numpy()), brute_force(acc, rcc), atol=1e-12)


def test_circle_inward_exact_chord_distance_small_tool():
    """A negligible tool (C_C = C_L, n = u): inward radial error δ < 0 on a circle is
    |δ| cos(Δφ/2) from the chord, (1.18)/(1.19); outward it is δ, (1.20)."""
    tool = Tool.ball(1e-9)
    rho, dphi, nk = 20.0, 0.01, 300
    cc, n, f = circle(nk, rho, dphi)
    ref = cam(tool, cc, n, f, tilt_deg=0.0)
    for delta, expect in ((0.05, 0.05), (-0.05, -0.05 * np.cos(dphi / 2))):
        cca, _, _ = circle(nk, rho + delta, dphi)
        act = cam(tool, cca, n, f, tilt_deg=0.0)
        eps = contour_error_cl(ref, act, tool, 0.0, 0.0)["eps_c"].to_numpy()
        np.testing.assert_allclose(eps[1:-1], expect, atol=1e-9)


def test_before_first_and_after_last_reference_point():
    tool = Tool.ball(1e-9)
    cc, n, f = line(20, 0.5)
    ref = cam(tool, cc, n, f, tilt_deg=0.0)
    act = ref.copy()
    act[0, :3] = cc[0] - np.array([0.0, 3.0, -4.0])  # 3 mm before the start, 4 mm above
    act[-1, :3] = cc[-1] + np.array([0.0, 6.0, -8.0])  # 6 mm past the end, 8 mm below
    eps = contour_error_cl(ref, act, tool, 0.0, 0.0)["eps_c"].to_numpy()
    assert abs(eps[0] - 5.0) < 1e-9 and abs(eps[-1] + 10.0) < 1e-9


@pytest.mark.parametrize("estimator", ["exact", "thesis"])
@pytest.mark.parametrize("tool", TOOLS, ids=lambda t: t.kind)
def test_tracking_lag_has_zero_contour_error_fig_1_15(tool, estimator):
    nk = 500
    a = np.cumsum(0.004 + 0.002 * np.sin(0.1 * np.arange(nk)))  # uneven sampling
    rho, pitch = 15.0, 0.8
    cc = np.stack([rho * np.cos(a), rho * np.sin(a), pitch * a], axis=1)
    n = np.stack([np.cos(a), np.sin(a), 0 * a], axis=1)
    f = _unit(np.stack([-rho * np.sin(a), rho * np.cos(a), np.full(nk, pitch)], axis=1))
    ref = cam(tool, cc, n, f, yaw_deg=10.0)
    act = shifted(ref, 9)
    df = contour_error_cl(ref, act, tool, TILT, 10.0, estimator)
    assert np.max(np.abs(df["eps_c"].to_numpy())) < 1e-9
    assert df["e_t"].to_numpy()[100:].min() > 0.2


def test_flank_milling_eq_1_22_to_1_26():
    """Straight flank: the actual tool translated by d along the plane normal and
    turned by a small angle about f: ε_L = |d|, ε_H = |d + H sin γ|, ε_F = max."""
    tool = Tool.ball(5.0)
    nk, H = 40, 20.0
    s = 0.3 * np.arange(nk)
    ref = np.zeros((nk, 6))
    ref[:, 1] = s
    ref[:, 5] = 1.0  # u = z, f = y, plane (y, z), normal x
    g, d = 1e-3, 0.004
    act = ref.copy()
    act[:, 0] += d
    act[:, 3:] = [np.sin(g), 0.0, np.cos(g)]
    df = contour_error_cl(ref, act, tool, 0.0, 0.0, "thesis", flank_height=H)
    np.testing.assert_allclose(df["eps_fl"].to_numpy(), d, atol=1e-12)
    np.testing.assert_allclose(df["eps_fh"].to_numpy(), d + H * np.sin(g), atol=1e-12)
    np.testing.assert_allclose(df["eps_f"].to_numpy(), d + H * np.sin(g), atol=1e-12)
    np.testing.assert_allclose(df["eps_u"].to_numpy(), np.degrees(g), atol=1e-9)


# ------------------------------------------------------------------ property tests
path_kind = st.sampled_from(["line", "circle", "helix"])
settings_ = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _random_case(kind, seed, tool):
    rng = np.random.default_rng(seed)
    if kind == "line":
        cc, n, f = line(120, 0.25)
    else:
        cc, n, f = circle(200, 12.0 + 10 * rng.random(), 0.01, 0.0 if kind == "circle" else 1.0)
    ref = cam(tool, cc, n, f)
    noise = rng.normal(scale=0.01, size=cc.shape)
    act = shifted(cam(tool, cc + noise, n, f), int(rng.integers(0, 6)))
    return ref, act, rng


@settings_
@given(kind=path_kind, seed=st.integers(0, 10_000))
def test_property_bounded_by_nearest_vertex_and_brute_force(kind, seed):
    tool = Tool.ball(5.0)
    ref, act, _ = _random_case(kind, seed, tool)
    df = contour_error_cl(ref, act, tool, TILT, 0.0)
    rcc = reference_contacts(ref, tool, TILT).select(["cc_x", "cc_y", "cc_z"]).to_numpy()
    acc = df.select(["cc_x", "cc_y", "cc_z"]).to_numpy()
    eps = np.abs(df["eps_c"].to_numpy())
    nearest_vertex = np.sqrt(np.min(np.sum((acc[:, None, :] - rcc[None, :, :]) ** 2, axis=2), axis=1))
    assert np.all(eps <= nearest_vertex + 1e-12)
    np.testing.assert_allclose(eps, brute_force(acc, rcc), atol=1e-12)


@settings_
@given(kind=path_kind, seed=st.integers(0, 10_000), ang=st.floats(-np.pi, np.pi), tr=st.floats(-500, 500))
def test_property_rigid_motion_invariance(kind, seed, ang, tr):
    tool = Tool.toric(5.0, 2.0)
    ref, act, rng = _random_case(kind, seed, tool)
    ax = _unit(rng.normal(size=3))
    K = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
    R = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
    t = np.array([tr, -0.5 * tr, 0.25 * tr])

    def move(p):
        q = p.copy()
        q[:, :3] = p[:, :3] @ R.T + t
        q[:, 3:] = p[:, 3:] @ R.T
        return q

    e1 = contour_error_cl(ref, act, tool, TILT, 0.0)["eps_c"].to_numpy()
    e2 = contour_error_cl(move(ref), move(act), tool, TILT, 0.0)["eps_c"].to_numpy()
    np.testing.assert_allclose(e1, e2, atol=1e-9)


@settings_
@given(kind=path_kind, seed=st.integers(0, 10_000), delta=st.floats(0.002, 0.05))
def test_property_sign_flips_with_the_reference_normal(kind, seed, delta):
    """(1.21): the same contact points with the surface on the other side (n → −n)
    change under-cut into over-cut."""
    tool = Tool.ball(5.0)
    rng = np.random.default_rng(seed)
    if kind == "line":
        cc, n, f = line(120, 0.25)
    else:
        cc, n, f = circle(200, 12.0 + 10 * rng.random(), 0.01, 0.0 if kind == "circle" else 1.0)
    act_cc = cc + delta * n
    e1 = contour_error_cl(cam(tool, cc, n, f), cam(tool, act_cc, n, f), tool, TILT)["eps_c"].to_numpy()
    e2 = contour_error_cl(cam(tool, cc, -n, f), cam(tool, act_cc, -n, f), tool, TILT)["eps_c"].to_numpy()
    assert np.all(e1 > 0) and np.all(e2 < 0)
    if kind == "line":
        np.testing.assert_allclose(e1, -e2, atol=1e-9)


# ------------------------------------------------------------------ validation
def test_validation_fig_1_20_recovered_tilt(capsys):
    """Both estimators recover the programmed 5° on straight portions within 1e-4°;
    the exact one within 0.05° everywhere and C_C within 0.1 µm of the true points."""
    tool = Tool.ball(5.0)
    cc, n, f, kap = thesis_like_yz()
    ref = cam(tool, cc, n, f)
    straight = np.zeros(len(kap), bool)
    straight[2:] = (kap[2:] == 0) & (kap[:-2] == 0) & (kap[1:-1] == 0)
    report = {}
    for est in ("exact", "thesis"):
        rc = reference_contacts(ref, tool, TILT, 0.0, est)
        tilt = rc["tilt_deg"].to_numpy()
        err = rc.select(["cc_x", "cc_y", "cc_z"]).to_numpy() - cc
        report[est] = dict(
            straight=np.abs(tilt[straight] - 5).max(),
            everywhere=np.abs(tilt[2:] - 5).max(),
            tilt_min=tilt[2:].min(),
            tilt_max=tilt[2:].max(),
            cc_um=np.linalg.norm(err, axis=1).max() * 1e3,
            off_surface_um=np.abs(np.sum(err * n, axis=1)).max() * 1e3,
        )
        assert report[est]["straight"] < 1e-4
    with capsys.disabled():
        for est, r in report.items():
            print(
                f"\n[Fig 1.20] {est}: |θt−5°| straight {r['straight']:.2e}°, everywhere {r['everywhere']:.2e}° "
                f"(θt {r['tilt_min']:.3f}…{r['tilt_max']:.3f}°), C_C error {r['cc_um']:.4f} µm, "
                f"along n {r['off_surface_um']:.4f} µm"
            )
    assert report["exact"]["everywhere"] < 0.05
    assert report["exact"]["cc_um"] < 0.1
    # (1.10) is biased by about r κ sin θt on the curved portions
    assert report["thesis"]["everywhere"] > 1.0


# ------------------------------------------------------------------ batch entry point
def test_batch_sum_of_squares_equals_metric():
    tool = Tool.ball(5.0)
    cc, n, f = circle(400, 30.0, 0.01)
    ref = cam(tool, cc, n, f)
    cca, _, _ = circle(400, 30.01, 0.0099)
    act = cam(tool, cca, n, f)
    r = ContourReference(ref, "ball", 5.0, 5.0, TILT, 0.0)
    full = r.evaluate(act)["eps_c"]
    k0, h = 150, 25
    cands = np.stack([act[k0 : k0 + h], act[k0 : k0 + h] + np.array([0, 0, 1e-3, 0, 0, 0])])
    out = r.sum_sq_batch(cands, history=act[:k0])
    assert out[0] == np.cumsum(full[k0 : k0 + h] ** 2)[-1]  # bit for bit: same function, same order
    assert out[1] != out[0]
    bad = cands.copy()
    bad[1, 3, 0] = np.nan
    assert np.isinf(r.sum_sq_batch(bad, history=act[:k0])[1])


# ------------------------------------------------------------------ metrics
def test_summary_eq_3_4():
    df = pl.DataFrame({"eps_c": [0.001, -0.003, 0.002, 0.0], "eps_l": [0.0] * 4, "e_t": [1.0] * 4})
    s = contour_summary(df)
    assert s["mean_abs_um"] == pytest.approx(1.5)  # (3.4)
    assert s["rms_um"] == pytest.approx(np.sqrt((1 + 9 + 4) / 4))
    assert s["max_abs_um"] == pytest.approx(3.0)
    assert s["max_undercut_um"] == pytest.approx(2.0) and s["max_overcut_um"] == pytest.approx(-3.0)
    assert s["hist_counts"].sum() == 4 and s["n"] == 4


# ------------------------------------------------------------------ bad input
def test_bad_input_names_the_argument():
    tool = Tool.ball(5.0)
    cc, n, f = line(10)
    ref = cam(tool, cc, n, f)
    with pytest.raises(ValueError, match="act_clu.*9 samples"):
        contour_error_cl(ref, ref[:9], tool)
    bad = ref.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"ref_clu.*sample 4"):
        contour_error_cl(bad, ref, tool)
    with pytest.raises(ValueError, match=r"act_clu.*sample 4"):
        contour_error_cl(ref, bad, tool)
    dup = ref.copy()
    dup[5] = dup[4]
    with pytest.raises(ValueError, match=r"sample 5: zero-length"):
        contour_error_cl(dup, ref, tool)
    contour_error_cl(dup, ref, tool, drop_standstill=True)
    with pytest.raises(ValueError, match="tilt_deg"):
        contour_error_cl(ref, ref, tool, tilt_deg=90.0)
    with pytest.raises(ValueError, match="tilt_deg"):
        contour_error_cl(ref, ref, tool, tilt_deg=-95.0)
    with pytest.raises(ValueError, match="tool.r"):
        Tool.toric(2.0, 3.0)
    with pytest.raises(ValueError, match="tool.r"):
        Tool.ball(0.0)
    with pytest.raises(ValueError, match="shape"):
        contour_error_cl(ref[:, :5], ref, tool)
    with pytest.raises(ValueError, match="estimator"):
        contour_error_cl(ref, ref, tool, estimator="magic")


def test_core_rejects_bad_tools_directly():
    cc, n, f = line(10)
    ref = cam(Tool.ball(5.0), cc, n, f)
    with pytest.raises(ValueError, match="tool.r"):
        ContourReference(ref, "toric", 2.0, 3.0, 5.0, 0.0)
    with pytest.raises(ValueError, match="tool.r"):
        ContourReference(ref, "ball", 0.0, 0.0, 5.0, 0.0)
    with pytest.raises(ValueError, match="tilt_deg"):
        ContourReference(ref, "flat", 3.0, 0.0, 0.0, 0.0)


# ------------------------------------------------------------------ machine-level API
HAS_FKT = importlib.util.find_spec("oga_rs.kinematics") is not None


@pytest.mark.skipif(not HAS_FKT, reason="oga_rs.kinematics (FKT, another issue) is not in this branch yet")
def test_contour_error_from_joint_frames():
    from oga_rs.kinematics import fkt, ikt

    m = oga_rs.Machine.mikron_ucp710()
    tool = Tool.ball(5.0)
    cc, n, f, _ = thesis_like_yz(0.3)
    ref_clu = cam(tool, cc, n, f)
    q = ikt(m, ref_clu)
    sp = pl.DataFrame({"t": np.arange(len(q)) * 0.006, **{c: q[:, i] for i, c in enumerate("XYZAC")}})
    resp = sp.with_columns(pl.col("Y").shift(3).fill_null(strategy="backward"))
    df = oga_rs.contour_error(m, sp, resp, tool=tool, tilt_deg=5.0)
    assert df.columns == [
        "eps_c",
        "eps_l",
        "eps_u",
        "e_t",
        "cc_x",
        "cc_y",
        "cc_z",
        "segment",
        "cutter_bound",
        "flagged",
        "cutting",
    ]
    assert len(df) == len(sp)
    same = oga_rs.contour_error(m, sp, sp, tool=tool)
    assert np.abs(same["eps_c"].to_numpy()).max() < 1e-9
    np.testing.assert_allclose(fkt(m, q), ref_clu, atol=1e-9)


def test_contour_error_validates_frames():
    m = oga_rs.Machine.mikron_ucp710()
    sp = pl.DataFrame({c: np.zeros(5) for c in "XYZAC"})
    with pytest.raises(ValueError, match="response.*lacks.*C"):
        oga_rs.contour_error(m, sp, sp.drop("C"))
    bad = sp.with_columns(pl.Series("Z", [0.0, 0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="setpoints.*Z.*sample 2"):
        oga_rs.contour_error(m, bad, sp)
    with pytest.raises(ValueError, match="response.*4 samples"):
        oga_rs.contour_error(m, sp, sp.head(4))


# ------------------------------------------------------------------ dense planned setpoints (regression)
# The bundled part planned at F = 3 m/min: 14170 samples at 6 ms, stops at the
# G1 vertices, C_L steps from 0 to 0.3 mm (µm near the stops). On this path the
# exact estimator's reference tangent over consecutive vertices blew up (tilt up
# to 66°, C_C jumps of 5 mm), the actual feed from consecutive actual points was
# noise, and the ε_C tracker stuck: self ε_C reached 5.1 mm, mean |ε_C| of the
# simulated response 0.49 mm for ε_L 2 µm.
PART = "fixtures/parts/thesis_like_yza.cl"
KP_STAR = {"Y": 1.2, "Z": 1.8, "A": 1.0}
KF_STAR = {"Y": 0.9, "Z": 0.8, "A": 0.9}


@pytest.fixture(scope="module")
def dense_planned():
    from pathlib import Path

    m = oga_rs.Machine.mikron_ucp710()
    path = Path(__file__).resolve().parent.parent / PART
    sp = oga_rs.plan(
        m, oga_rs.read_toolpath(str(path)), feed=3.0, interpolation="linear"
    )  # the dense G1 case (14170 samples), deterministic
    resp = oga_rs.simulate(m, sp, kp=KP_STAR, kf=KF_STAR)
    return m, sp, resp


@pytest.mark.parametrize("lag", [0, 7])
@pytest.mark.parametrize("estimator", ["exact", "thesis"])
def test_dense_planned_self_comparison_is_zero(dense_planned, estimator, lag):
    """actual == reference (lag 0) or the reference delayed by `lag` samples (Fig 1.15)."""
    m, sp, _ = dense_planned
    assert len(sp) > 10_000
    resp = sp.select([pl.col(c).shift(lag).fill_null(strategy="backward") for c in "XYZAC"])
    df = oga_rs.contour_error(m, sp, resp, tool=Tool.ball(5.0), tilt_deg=5.0, estimator=estimator)
    # bounded by min_step (1e-6 mm): standstill samples merged into a vertex are that far from it
    assert np.abs(df["eps_c"].to_numpy()).max() < 1e-6
    # the matched segment follows the (delayed) sample index: never stuck behind
    seg = df["segment"].to_numpy()
    k = np.maximum(np.arange(len(seg)) - lag, 0)
    assert np.all(np.diff(seg) >= 0)
    assert np.all(seg <= k)
    assert np.all(seg >= k - 8)  # merged standstill samples, foot at the end of the previous segment


@pytest.mark.parametrize("estimator", ["exact", "thesis"])
def test_dense_planned_response_eps_c_of_the_order_of_eps_l(dense_planned, estimator):
    m, sp, resp = dense_planned
    df = oga_rs.contour_error(m, sp, resp, tool=Tool.ball(5.0), tilt_deg=5.0, estimator=estimator)
    e = np.abs(df["eps_c"].to_numpy())
    el = df["eps_l"].to_numpy()
    assert np.all(np.isfinite(e))
    # measured: mean 1.98 µm (exact), 1.95 µm (thesis); eps_l mean 2.01 µm; both max 53 µm = max eps_l
    assert e.mean() < 5e-3 and e.mean() < 2.0 * el.mean()
    assert e.max() < 0.1 and e.max() < 1.5 * el.max() + 1e-3


def test_dense_planned_exact_reference_is_sane(dense_planned):
    """The exact reference contact points: fixed point converged everywhere and the
    recovered tilt close to the programmed 5° (it was 2.5…66° before min_chord)."""
    from oga_rs.kinematics import fkt

    m, sp, _ = dense_planned
    ref = fkt(m, sp.select(list("XYZAC")).to_numpy())
    r = ContourReference(ref, "ball", 5.0, 5.0, TILT, 0.0, drop_standstill=True)
    assert r.n_not_converged == 0
    tilt = reference_contacts(ref, Tool.ball(5.0), TILT, drop_standstill=True)["tilt_deg"].to_numpy()
    assert np.abs(tilt - 5.0).max() < 0.5


def test_dense_planned_batch_equals_metric(dense_planned):
    """The searches' Σε² from a snapshot equals the metric's over the same samples."""
    from oga_rs.kinematics import fkt

    m, sp, resp = dense_planned
    ref = fkt(m, sp.select(list("XYZAC")).to_numpy())
    act = fkt(m, resp.select(list("XYZAC")).to_numpy())
    r = ContourReference(ref, "ball", 5.0, 5.0, TILT, 0.0, drop_standstill=True)
    full = r.evaluate(act)["eps_c"]
    k0, h = 9000, 25
    out = r.sum_sq_batch(act[None, k0 : k0 + h].copy(), history=act[:k0])
    assert out[0] == np.cumsum(full[k0 : k0 + h] ** 2)[-1]


# ------------------------------------------------------------------ brute-force cross-check on the bundled parts
def _brute_force_chunked(points, poly, chunk=200):
    return np.concatenate([brute_force(points[i : i + chunk], poly) for i in range(0, len(points), chunk)])


@pytest.mark.parametrize(
    "part, tilt, axes",
    [
        ("thesis_like_yza.cl", 5.0, ("Y", "Z", "A")),
        # Was xfail: at samples 9-13 the brute force found segments 0-2, 7-11
        # segments behind the tracker, up to 4e-4 mm closer. Those segments were
        # a spike of the reference C_C polyline (vertices 1-2 87 µm off, a fold
        # of 179.5°): the exact estimator's fixed point over the µm C_L steps of
        # the start from rest did not converge there and kept the (1.10) contact
        # (1° off in tilt on this part). Fixed in the estimator (the first
        # vertices take the backward pass's feeds), see
        # test_freeform_5axis_exact_reference_contacts.
        ("freeform_5axis.cl", 12.0, ("X", "Y", "Z", "A", "C")),
    ],
)
def test_brute_force_cross_check_on_bundled_parts(part, tilt, axes, capsys):
    """(1.18)–(1.20) on the bundled parts with a simulated response: the tracked
    |ε_C| equals the brute-force distance from the actual C_C to the whole
    reference C_C polyline (every segment, clamped), on every 5th sample."""
    from pathlib import Path

    from oga_rs.kinematics import fkt

    m = oga_rs.Machine.mikron_ucp710()
    path = Path(__file__).resolve().parent.parent / "fixtures" / "parts" / part
    sp = oga_rs.plan(m, oga_rs.read_toolpath(str(path)), feed=3.0)
    resp = oga_rs.simulate(m, sp, axes=axes)
    tool = Tool.ball(5.0)
    df = oga_rs.contour_error(m, sp, resp, tool=tool, tilt_deg=tilt)
    ref = fkt(m, sp.select(list("XYZAC")).to_numpy())
    rcc = reference_contacts(ref, tool, tilt, drop_standstill=True).select(["cc_x", "cc_y", "cc_z"]).to_numpy()
    # one row per sample: merged standstill samples repeat their vertex
    rcc = rcc[np.concatenate([[True], np.any(rcc[1:] != rcc[:-1], axis=1)])]
    acc = df.select(["cc_x", "cc_y", "cc_z"]).to_numpy()[::5]
    eps = np.abs(df["eps_c"].to_numpy()[::5])
    bf = _brute_force_chunked(acc, rcc)
    diff = np.max(np.abs(eps - bf))
    with capsys.disabled():
        print(
            f"\n{part}: {len(sp)} samples, {len(rcc)} vertices, mean |eps_c| {eps.mean() * 1e3:.3f} um, "
            f"max |tracked - brute force| {diff:.2e} mm"
        )
    assert eps.mean() > 1e-5  # a real response, not the reference itself
    assert diff < 1e-9


def test_freeform_5axis_exact_reference_contacts(capsys):
    """Fig 1.20 on the bundled 5-axis part planned from rest (C_L steps from
    0.6 µm): the exact estimator converges at every vertex, recovers the
    programmed 12° tilt within 0.05° everywhere (the start included: vertices
    1-2 were 1° off, not converged) and puts C_C on the part surface
    z = h(x, y) of the generator within 1 µm (distance along the surface normal)."""
    import sys
    from pathlib import Path

    from oga_rs.kinematics import fkt

    parts = Path(__file__).resolve().parent.parent / "fixtures" / "parts"
    spec = importlib.util.spec_from_file_location("generate_parts", parts / "generate_parts.py")
    gen = importlib.util.module_from_spec(spec)
    sys.modules["generate_parts"] = gen  # dataclasses look their module up
    spec.loader.exec_module(gen)
    m = oga_rs.Machine.mikron_ucp710()
    sp = oga_rs.plan(m, oga_rs.read_toolpath(str(parts / "freeform_5axis.cl")), feed=3.0)
    ref = fkt(m, sp.select(list("XYZAC")).to_numpy())
    steps = np.linalg.norm(np.diff(ref[:, :3], axis=0), axis=1)
    assert steps[0] < 1e-3  # a start from rest: µm steps, far below min_chord
    tool = Tool.ball(5.0)
    r = ContourReference(ref, "ball", 5.0, 5.0, gen.TILT_5AX, 0.0, drop_standstill=True)
    assert r.estimator == "exact" and r.n_not_converged == 0
    rc = reference_contacts(ref, tool, gen.TILT_5AX, drop_standstill=True)
    tilt_err = np.abs(rc["tilt_deg"].to_numpy() - gen.TILT_5AX)
    x, y, z = rc.select(["cc_x", "cc_y", "cc_z"]).to_numpy().T
    h, (hx, hy), _ = gen._surface(x, y)
    off = np.abs(z - h) / np.sqrt(1 + hx**2 + hy**2)
    with capsys.disabled():
        print(
            f"\nfreeform_5axis exact reference: |θt−12°| max {tilt_err.max():.4f}° (first 20 vertices {tilt_err[:20].max():.4f}°), "
            f"C_C off the surface max {off.max() * 1e3:.3f} µm"
        )
    assert tilt_err.max() < 0.05
    assert off.max() < 1e-3
