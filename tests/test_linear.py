"""Linear analysis: identification, the position open loop, margins, K^P,max.

Thesis Ch.3 §1.2, (2.28), (2.39), (3.1)–(3.3), Table 3.1. Published models are
loaded from fixtures/expected/linear_models.json.
"""

from __future__ import annotations

import json
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from oga_rs import linear

FIX = json.loads((Path(__file__).parent.parent / "fixtures/expected/linear_models.json").read_text())
M31, M32, M33 = FIX["eq_3_1"], FIX["eq_3_2"], FIX["eq_3_3"]
SCALE = 1000.0 / 60.0


def half_ulp(s: str) -> float:
    """Half a unit of the last printed digit of a coefficient string."""
    exp = Decimal(s).as_tuple().exponent
    return 0.5 * 10.0 ** int(exp)


def prbs(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.where(rng.random(n) < 0.5, -1.0, 1.0)


# ------------------------------------------------------------------ (3.1)–(3.3)


def test_eq_3_1_in_series_with_eq_3_2_gives_eq_3_3():
    """(3.1) × (3.2) = (3.3) to the printed precision: each coefficient within
    half a unit of (3.3)'s last printed digit plus the rounding of (3.1)
    propagated through the product (q⁻³ differs by 1e-5: −0.08694 computed,
    −0.08693 printed, which the rounding of 0.1411 and 0.05416 explains)."""
    num, den = linear.with_integrator(M31["num"], M31["den"], M32["num"][0])
    assert num.size == 3 and den.size == 5
    n31 = [half_ulp(s) for s in M31["num_printed"]]
    d31 = [half_ulp(s) for s in M31["den_printed"]]
    te = M32["num"][0]
    for i, s in enumerate(M33["num_printed"]):
        tol = half_ulp(s) + te * n31[i] + 1e-15
        assert abs(num[i] - float(s)) <= tol, (i, num[i], s)
    for i, s in enumerate(M33["den_printed"]):
        # den33_i = den31_i − den31_{i−1}
        prop = (d31[i] if i < len(d31) else 0.0) + (d31[i - 1] if i >= 1 else 0.0)
        if i == 0:
            prop = 0.0
        tol = half_ulp(s) + prop + 1e-15
        assert abs(den[i] - float(s)) <= tol, (i, den[i], s)
    # and the integrator is exact in the product, unlike in the printed (3.3)
    assert abs(den.sum()) < 1e-15
    assert abs(np.sum(M33["den"])) > 1e-4


def test_eq_3_3_phase_reaches_minus_180_at_nyquist():
    """DIGEST check of (3.3): the phase reaches −180° exactly at the Nyquist
    frequency π/Te, where |G| = −50.24 dB."""
    m = linear.margin(M33["num"], M33["den"], M33["dt"])
    assert m.w_gm == pytest.approx(np.pi / M33["dt"], rel=1e-12)
    assert m.gm_db == pytest.approx(-M33["nyquist_gain_db_digest"], abs=0.005)
    g = linear.freqresp(M33["num"], M33["den"], M33["dt"], [np.pi / M33["dt"]])[0]
    assert g.real < 0 and abs(g.imag) < 1e-15


@pytest.mark.parametrize("which", ["printed (3.3)", "(3.1)x(3.2)"])
def test_table_3_1_kp_max_y_is_3_4(which):
    """Table 3.1 / (2.39): K_Y^P,max = 3.4 on a 0.1 grid from (3.3) with (2.28)
    (GM ≥ 15 dB, PM ≥ 70°, loop gain K^P·1000/60 in 1/s); exact bound ≈ 3.47,
    the gain margin binds, PM ≈ 88° at 3.4."""
    if which == "printed (3.3)":
        num, den = M33["num"], M33["den"]
    else:
        num, den = linear.with_integrator(M31["num"], M31["den"], 0.006)
    r = linear.max_gain(num, den, 0.006, gm_db=15, pm_deg=70, scale=SCALE, step=0.1)
    assert r.k_max == pytest.approx(M33["kp_max_table_3_1"], abs=1e-9)
    assert r.k_exact == pytest.approx(M33["kp_max_exact_digest"], abs=0.005)
    assert r.binding == "gain margin"
    assert r.pm_deg == pytest.approx(M33["pm_at_kp_max_digest"], abs=1.5)
    assert r.gm_db >= 15.0
    m34 = linear.margin(np.asarray(num) * 3.4 * SCALE, den, 0.006)
    m35 = linear.margin(np.asarray(num) * 3.5 * SCALE, den, 0.006)
    assert m34.gm_db >= 15.0 > m35.gm_db
    assert m34.pm_deg >= 70.0 and m35.pm_deg >= 70.0
    # the exact bound is where GM = 15 dB: 50.24 dB − 20 log10(K·1000/60) = 15
    g0 = linear.margin(num, den, 0.006).gm_db
    assert r.k_exact == pytest.approx(10 ** ((g0 - 15.0) / 20.0) / SCALE, rel=1e-9)
    assert linear.closed_loop_stable(num, den, r.k_exact * SCALE * 0.999)


def test_gain_margin_scales_with_gain():
    """(2.28) on K·G: GM(K) = GM(1) − 20 log10 K, the phase crossover does not move."""
    g1 = linear.margin(M33["num"], M33["den"], 0.006)
    for k in (0.5, 10.0, 56.0):
        gk = linear.margin(np.asarray(M33["num"]) * k, M33["den"], 0.006)
        assert gk.gm_db == pytest.approx(g1.gm_db - 20 * np.log10(k), abs=1e-10)
        assert gk.w_gm == pytest.approx(g1.w_gm)


# ------------------------------------------------------------------ margins are exact


def _rand_stable_loop(rng, order):
    poles = []
    while len(poles) < order:
        if order - len(poles) >= 2 and rng.random() < 0.5:
            r, th = rng.uniform(0.2, 0.95), rng.uniform(0.1, 3.0)
            poles += [r * np.exp(1j * th), r * np.exp(-1j * th)]
        else:
            poles.append(rng.uniform(-0.9, 0.95))
    den = np.real(np.poly(poles))
    den = np.convolve(den, [1.0, -1.0])  # with the position integrator
    num = np.concatenate([[0.0], rng.normal(size=order)])
    return num * rng.uniform(0.01, 2.0), den


@pytest.mark.parametrize("seed", range(12))
def test_margins_match_a_dense_frequency_grid(seed):
    """The exact crossovers (2.28) agree with a brute-force 200 000-point grid:
    L is real negative at w_gm with −20 log10|L| = GM, |L| = 1 at w_pm with the
    reported PM, and PM is the smallest |PM| of all grid crossings."""
    rng = np.random.default_rng(seed)
    num, den = _rand_stable_loop(rng, int(rng.integers(1, 5)))
    dt = 0.001
    m = linear.margin(num, den, dt)
    w = np.linspace(1e-3, np.pi / dt, 200_000)
    h = linear.freqresp(num, den, dt, w)
    if np.isfinite(m.gm_db):
        lg = linear.freqresp(num, den, dt, [m.w_gm])[0]
        assert lg.real < 0 and abs(lg.imag) < 1e-9 * abs(lg)
        assert m.gm_db == pytest.approx(-20 * np.log10(abs(lg)), abs=1e-9)
    if np.isfinite(m.pm_deg):
        lp = linear.freqresp(num, den, dt, [m.w_pm])[0]
        assert abs(lp) == pytest.approx(1.0, abs=1e-9)
        assert m.pm_deg == pytest.approx(np.remainder(np.degrees(np.angle(lp)), 360) - 180, abs=1e-9)
        idx = np.nonzero(np.diff(np.sign(np.abs(h) - 1.0)))[0]
        pms = np.remainder(np.degrees(np.angle(h[idx])), 360) - 180
        assert abs(m.pm_deg) <= np.min(np.abs(pms)) + 0.05
    else:
        assert np.all(np.abs(h) < 1.0) or np.all(np.abs(h) > 1.0)


def test_known_loop_margins():
    """Closed form: L = k q⁻¹/(1 − q⁻¹) has |L| = 1 at 2 sin(θ/2) = k, PM = 90° − θ/2,
    and its phase reaches −180° at Nyquist with |L| = k/2."""
    k = 0.5
    m = linear.margin([0, k], [1, -1], 1.0)
    th = 2 * np.arcsin(k / 2)
    assert m.w_pm == pytest.approx(th, abs=1e-12)
    assert m.pm_deg == pytest.approx(90 - np.degrees(th) / 2, abs=1e-9)
    assert m.gm_db == pytest.approx(-20 * np.log10(k / 2), abs=1e-12)
    assert m.w_gm == pytest.approx(np.pi)


def test_no_crossings_give_infinite_margins():
    """python-control convention: no −180° crossing → GM = inf, no |L| = 1 → PM = inf."""
    m = linear.margin([0.1], [1, -0.5], 1.0)  # 0.1/(1 − 0.5q⁻¹): phase ≥ −30°, |L| < 1
    assert m.gm_db == np.inf and np.isnan(m.w_gm)
    assert m.pm_deg == np.inf and np.isnan(m.w_pm)


# ------------------------------------------------------------------ responses


def test_responses_and_freqresp_against_numpy():
    """Time and frequency responses of (3.1): step/impulse vs the difference equation,
    freqresp vs direct evaluation, static gain of (3.1) ≈ 1, overshoot ≈ 1.26 (DIGEST)."""
    num, den = np.array(M31["num"]), np.array(M31["den"])
    y = linear.step_response(num, den, 200)
    h = linear.impulse_response(num, den, 200)
    assert np.allclose(np.cumsum(h), y, atol=1e-13)
    assert y[-1] == pytest.approx(num.sum() / den.sum(), rel=1e-9)
    assert y.max() == pytest.approx(1.26, abs=0.02)
    w = np.linspace(0, np.pi / 0.006, 50)
    z = np.exp(-1j * w * 0.006)
    direct = np.polyval(num[::-1], z) / np.polyval(den[::-1], z)
    assert np.allclose(linear.freqresp(num, den, 0.006, w), direct, rtol=1e-13)
    assert np.allclose(linear.polymul([1, 2, 3], [4, 5]), np.convolve([1, 2, 3], [4, 5]))
    u = np.sin(np.arange(100) * 0.1)
    assert np.allclose(
        linear.lsim(num, den, u)[:3], [0, 1.16 * u[0], 1.16 * u[1] - 0.3656 * u[0] + 0.4007 * 1.16 * u[0]]
    )


def test_nichols_data_for_fig_3_5():
    """Black–Nichols data (Fig 3.5) of K^P·(3.3): continuous phase starting in
    (−360°, 0], gain in dB equal to 20 log10 |G|, and −180° at Nyquist."""
    w = linear.frequencies(0.006, n=400)
    assert w[-1] == pytest.approx(np.pi / 0.006)
    num = np.asarray(M33["num"]) * 3.4 * SCALE
    ph, g = linear.nichols(num, M33["den"], 0.006, w)
    assert -360 < ph[0] <= 0
    assert np.max(np.abs(np.diff(ph))) < 90
    assert ph[-1] == pytest.approx(-180.0, abs=1e-6)
    assert np.allclose(g, 20 * np.log10(np.abs(linear.freqresp(num, M33["den"], 0.006, w))))
    assert -g[-1] == pytest.approx(linear.margin(num, M33["den"], 0.006).gm_db, abs=1e-9)


def test_poles_and_stability():
    """Poles of the printed (3.3): the integrator of (3.2) sits at z ≈ 1.00037
    because of the rounding; stability by the Jury test."""
    p = linear.poles(M33["den"])
    near1 = p[np.argmin(np.abs(p - 1))]
    assert abs(near1 - 1) < 1e-3 and abs(near1) > 1
    assert not linear.is_stable(M33["den"])
    assert linear.is_stable(M31["den"])
    assert linear.closed_loop_stable(M33["num"], M33["den"], 3.4 * SCALE)
    assert not linear.closed_loop_stable(M33["num"], M33["den"], 20 * SCALE)


def test_force_integrator():
    """(4.10) with an exact integrator: A(1) = 0 by the least-squares factor (1 − q⁻¹)
    or by rescaling the last coefficient."""
    a = FIX["eq_4_10"]["a"]
    for method in ("ls", "last", [1.0, 1.0, 0.0, 0.0]):
        f = linear.force_integrator(a, method)
        assert abs(f.sum()) < 1e-15 and f[0] == 1.0
    ls = linear.force_integrator(a, "ls")
    # least squares: the smallest ‖Δa‖ with a(1) = 0 moves every coefficient by −a(1)/4
    assert np.allclose(ls - a, -np.sum(a) / 4 * np.r_[0, 1, 1, 1, 1])
    last = linear.force_integrator(a, "last")
    assert np.allclose(last[:4], a[:4]) and last[4] == pytest.approx(-(1 + sum(a[1:4])))


# ------------------------------------------------------------------ identification


def test_arx_recovers_known_third_order_model_exactly():
    """Least-squares ARX (Ch.3 §1.2) recovers a known 3rd-order model with a
    2-sample delay exactly from noise-free PRBS data."""
    num = np.array([0.0, 0.0, 0.5, -0.2])
    den = np.array([1.0, -1.2, 0.5, -0.08])
    u = prbs(500)
    y = linear.lsim(num, den, u)
    n, d = linear.identify_arx(u, y, na=3, nb=2, delay=2)
    assert np.allclose(n, num, atol=1e-10) and np.allclose(d, den, atol=1e-10)


def test_arx_recovers_eq_3_1_from_its_own_step():
    """(3.1) identified back from its simulated velocity step of V^max/2 = 15 m/min,
    the excitation of Ch.3 §1.2, with orders na = 3, nb = 2, delay 1."""
    u = np.r_[np.zeros(10), np.full(300, 15.0)]
    y = linear.lsim(M31["num"], M31["den"], u)
    n, d = linear.identify_arx(u, y, na=3, nb=2, delay=1)
    assert np.allclose(n, M31["num"], atol=1e-9)
    assert np.allclose(d, M31["den"], atol=1e-9)
    # then (3.2) gives (3.3)'s K^P,max back
    pn, pd = linear.with_integrator(n, d, 0.006)
    assert linear.max_gain(pn, pd, 0.006).k_max == pytest.approx(3.4)


def test_arx_with_noise_is_unbiased_enough():
    """With white equation noise (the ARX assumption) the estimate converges."""
    rng = np.random.default_rng(3)
    u = prbs(20000, seed=4)
    e = 0.01 * rng.normal(size=u.size)
    num, den = np.array(M31["num"]), np.array(M31["den"])
    y = linear.lsim(num, den, u) + linear.lsim([1.0], den, e)
    n, d = linear.identify_arx(u, y, 3, 2, 1)
    assert np.allclose(d, den, atol=5e-3) and np.allclose(n, num, atol=5e-3)


@pytest.mark.parametrize(
    "args, match",
    [
        (([], [], 3, 2, 1), "empty"),
        (([1.0, 2.0], [1.0], 1, 1, 1), "length"),
        (([1.0] * 10, [1.0] * 9 + [np.nan], 1, 1, 1), "not finite"),
        (([1.0] * 6, [1.0] * 6, 3, 2, 1), "orders larger than the data allow"),
        (([1.0] * 50, [1.0] * 50, 3, 2, 1), "linearly dependent"),
        (([1.0] * 10, [1.0] * 10, -1, 2, 1), "na"),
        (([1.0] * 10, [1.0] * 10, 1, 0, 1), "nb"),
    ],
)
def test_arx_bad_input(args, match):
    """ARX identification rejects empty records, orders larger than the data allow,
    non-finite data and non-exciting inputs with a clear ValueError."""
    with pytest.raises(ValueError, match=match):
        linear.identify_arx(*args)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: linear.margin([1.0], [0.0, 1.0], 0.006), "improper"),
        (lambda: linear.margin([0, 1.0], [1.0, -1.5], 0.006), "unit circle"),
        (lambda: linear.margin([0, 1.0], [1.0, 1.0], 0.006), "unit circle"),
        (lambda: linear.margin([], [1.0, -0.5], 0.006), "empty"),
        (lambda: linear.margin([0.0], [1.0, -0.5], 0.006), "identically zero"),
        (lambda: linear.margin([1.0], [1.0, np.inf], 0.006), "not finite"),
        (lambda: linear.margin([1.0], [1.0, -0.5], 0.0), "dt"),
        (lambda: linear.margin([[1.0]], [1.0, -0.5], 0.006), "1-D"),
        (lambda: linear.max_gain(M33["num"], M33["den"], 0.006, step=0), "step"),
        (lambda: linear.max_gain(M33["num"], M33["den"], 0.006, scale=-1), "scale"),
        (lambda: linear.max_gain([0, 1.0], [1.0, -2.0], 0.006), "unit circle"),
        (lambda: linear.freqresp([1.0], [1.0], 0.006, [-1.0]), "frequency"),
        (lambda: linear.step_response([1.0], [0.0], 5), "improper"),
        (lambda: linear.with_integrator([1.0], [1.0], -0.006), "te"),
        (lambda: linear.force_integrator([1.0, 0.5], "bogus"), "method"),
    ],
)
def test_bad_models_raise_value_error(call, match):
    """Margins (2.28) make no sense for improper or unstable open loops: clear ValueError."""
    with pytest.raises(ValueError, match=match):
        call()
