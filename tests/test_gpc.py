"""GPC synthesis in RST form: thesis Ch.4 §3, (4.6)–(4.11), Tables 4.3–4.5,
Figs 4.16/4.17. The printed (4.11) is fixtures/expected/gpc_4_11.json, the
model (4.10) fixtures/expected/linear_models.json."""

from __future__ import annotations

import json
from functools import reduce
from pathlib import Path

import numpy as np
import pytest

from oga_rs import gpc, linear

ROOT = Path(__file__).parent.parent
EXP = json.loads((ROOT / "fixtures/expected/gpc_4_11.json").read_text())
M410 = json.loads((ROOT / "fixtures/expected/linear_models.json").read_text())["eq_4_10"]
A, B = np.array(M410["a"]), np.array(M410["b"])
C = reduce(np.convolve, EXP["design"]["c_factors"])
D = EXP["design"]
LAM = D["lam"]


def design(a=A, lam=LAM, **kw):
    args = dict(n1=D["n1"], n2=D["n2"], nu=D["nu"]) | kw
    return gpc.design(a, B, C, args["n1"], args["n2"], args["nu"], lam)


def rel_errors(rst):
    return {
        "r": np.abs(rst.r / np.array(EXP["r"]) - 1),
        "s": np.abs(rst.s / np.array(EXP["s"]) - 1),
        "t": np.abs(rst.t / np.array(EXP["t"]) - 1),
    }


def test_eq_4_11_structure():
    """(4.11) from (4.10) and Table 4.5: R and the left side Δ·S of degree 3,
    T(q) from q⁻¹ to q¹², the (1 − q⁻¹) of C cancelled."""
    rst = design()
    assert rst.r.size == 4 and rst.s.size == 4 and rst.t.size == 14
    assert rst.s[0] == 1.0
    assert rst.t_first_power == EXP["t_first_power"] == -1
    assert list(rst.t_powers()) == list(range(-1, 13))
    assert rst.delta_cancelled == 1
    assert rst.k.size == D["n2"] - D["n1"] + 1


def test_eq_4_11_within_3_percent_of_printed():
    """(4.11): every coefficient of R, Δ·S and T from the printed (4.10) within 3 %."""
    err = rel_errors(design())
    worst = max(e.max() for e in err.values())
    assert worst < EXP["tolerance_printed_model"], err


@pytest.mark.parametrize("method", ["ls", "last"])
def test_eq_4_11_within_1_5_percent_with_exact_integrator(method):
    """(4.11) within 1.5 % once A(q⁻¹) of (4.10) has an exact integrator, A(1) = 0
    ('ls': (1 − q⁻¹) factored out by least squares; 'last': last coefficient rescaled);
    then R(1) = T(1) (zero static error; the printed coefficients sum to 1.8414)."""
    a = linear.force_integrator(A, method)
    rst = design(a=a)
    err = rel_errors(rst)
    worst = max(e.max() for e in err.values())
    assert worst < EXP["tolerance_exact_integrator"], err
    r1, t1 = rst.static_gains()
    assert r1 == pytest.approx(t1, rel=1e-10)
    assert r1 == pytest.approx(EXP["static_gain_printed"], rel=0.005)


def test_printed_model_has_no_exact_integrator():
    """(4.10) as printed: A(1) = 2.8e-4 ≠ 0 (pole at z ≈ 0.990), hence R(1) ≠ T(1)."""
    assert np.sum(A) == pytest.approx(2.8e-4, abs=1e-9)
    r1, t1 = design().static_gains()
    assert abs(r1 - t1) > 0.1


def test_nu_1_is_the_carma_formula():
    """DIGEST GPC fact, Nu = 1: k_j = s_j/(Σ s_j² + λ) with s_j the step response of
    q⁻¹B/A, R = Σ k_j F′_j (C′ = E_j A + q⁻ʲ F′_j, C′ = C/(1 − q⁻¹)),
    T(q) = C′(q⁻¹) Σ k_j q^j."""
    a = linear.force_integrator(A, "ls")
    rst = design(a=a)
    s = linear.step_response(np.r_[0.0, B], a, D["n2"] + 1)[1:]
    k = s / (np.sum(s**2) + LAM)
    assert np.allclose(rst.k, k, rtol=1e-10)
    cp = np.convolve([1, -0.8], [1, -0.9])
    r = np.zeros(4)
    for j in range(1, D["n2"] + 1):
        # long division C′/A to j terms; F′_j = q^j (C′ − E_j A)
        e = np.zeros(j)
        rem = np.zeros(j + a.size + cp.size)
        rem[: cp.size] = cp
        for i in range(j):
            e[i] = rem[i]
            rem[i : i + a.size] -= e[i] * a
        f = rem[j : j + a.size - 1]
        r += k[j - 1] * f
    assert np.allclose(rst.r, r, rtol=1e-9)
    t = np.convolve(cp, k[::-1])[::-1]  # powers q^-1 … q^12, lowest first
    assert np.allclose(rst.t, t, rtol=1e-9)


def _direct_move(a, b, y, u, t, w, n1, n2, nu, lam):
    """Minimise (4.7) directly: free response by simulating A y = B u(t−1) with u held."""
    yy = list(y[: t + 1])
    uu = list(u[:t]) + [u[t - 1] if t > 0 else 0.0] * (n2 + 1)
    for s in range(t + 1, t + n2 + 1):
        acc = sum(b[i] * uu[s - 1 - i] for i in range(len(b)) if s - 1 - i >= 0)
        acc -= sum(a[i] * yy[s - i] for i in range(1, len(a)) if s - i >= 0)
        yy.append(acc)
    g = linear.step_response(np.r_[0.0, b], a, n2 + 1)[1:]
    G = np.zeros((n2 - n1 + 1, nu))
    for i, j in enumerate(range(n1, n2 + 1)):
        for l in range(nu):
            if j - 1 - l >= 0:
                G[i, l] = g[j - 1 - l]
    err = np.array([w[min(t + j, len(w) - 1)] - yy[t + j] for j in range(n1, n2 + 1)])
    du = np.linalg.solve(G.T @ G + lam * np.eye(nu), G.T @ err)
    return (u[t - 1] if t > 0 else 0.0) + du[0]


@pytest.mark.parametrize(
    "c, n1, n2, nu, lam",
    [([1.0], 1, 10, 3, 0.01), ([1.0, -0.8], 2, 15, 4, 0.1), ([1.0, -1.7, 0.72], 1, 8, 2, 0.0)],
)
def test_general_gpc_equals_direct_minimisation_of_4_7(c, n1, n2, nu, lam):
    """(4.7)–(4.9), general Nu, N1 and C: the RST move equals the minimiser of (4.7)
    computed directly on the noise-free model."""
    a, b = np.array([1.0, -1.5, 0.56]), np.array([0.1, 0.05])
    rst = gpc.design(a, b, c, n1, n2, nu, lam)
    tt = np.arange(90)
    w = np.where(tt < 20, 0.0, 1.0 + 0.1 * np.sin(0.3 * tt))  # nothing to anticipate before t = 0
    y, u = gpc.simulate(rst, a, b, w)
    for t in (0, 6, 12, 25, 40, 60):
        assert _direct_move(a, b, y, u, t, w, n1, n2, nu, lam) == pytest.approx(u[t], rel=1e-8, abs=1e-10)


def test_rst_step_has_zero_static_error_and_no_integral_action():
    """R(1) = T(1) ⇒ zero static error on the setpoint (4.11). With C ∋ (1 − q⁻¹) there
    is no integral action (Ch.4 §3.3.2: removed on purpose), so a constant input
    disturbance leaves a static error; with C = C′ the integral action removes it."""
    a = linear.force_integrator(A, "ls")
    n = 4000
    rst = design(a=a)
    y, u = gpc.step(rst, a, B, n)
    assert y[-1] == pytest.approx(1.0, abs=1e-9)
    d = np.full(n, 0.1)
    y0, _ = gpc.simulate(rst, a, B, np.zeros(n), d_in=d)
    assert abs(y0[-1]) > 1e-4
    rst_int = gpc.design(a, B, np.convolve([1, -0.8], [1, -0.9]), 1, 12, 1, LAM)
    assert rst_int.delta_cancelled == 0
    y1, _ = gpc.simulate(rst_int, a, B, np.zeros(n), d_in=d)
    assert abs(y1[-1]) < 1e-8


def test_fig_4_17_gpc_margins_meet_2_28_and_are_below_p_ffw():
    """Fig 4.17 (f2a vs f1a, Y axis): the GPC loop of (4.11) (broken at the plant input)
    meets (2.28), with smaller GM and PM than the P+FFW loop at K_Y^P* = 1.5 (Table 4.4)."""
    a = linear.force_integrator(A, "ls")
    rst = design(a=a)
    m = gpc.margins(rst, a, B, D["dt"])
    assert m.stable and m.gm_db >= 15 and m.pm_deg >= 70
    p = linear.margin(np.r_[0.0, B] * 1.5 * 1000 / 60, a, D["dt"])
    assert p.gm_db > m.gm_db and p.pm_deg > m.pm_deg
    num, den = gpc.loop(rst, a, B)
    assert linear.margin(num, den, D["dt"]) == pytest.approx(tuple(m[:4]))
    # K^global scales the loop: the gain margin drops by 20 log10 K^global
    m2 = gpc.margins(rst, a, B, D["dt"], k_global=2.0)
    assert m2.gm_db == pytest.approx(m.gm_db - 20 * np.log10(2.0))
    kg = gpc.max_global_gain(rst, a, B, D["dt"])
    assert kg.k_max >= 1.0 and kg.k_exact >= kg.k_max


def test_lambda_sweep_over_thesis_grid():
    """Ch.4 §3.3.2: λ over [0.0001 : 0.0001 : 0.01] — margins per λ, R(1) = T(1) each;
    the row λ = 0.0002 is the (4.11) design."""
    a = linear.force_integrator(A, "ls")
    df = gpc.lambda_sweep(a, B, C, 1, 12, 1, dt=D["dt"])
    assert df.height == 100
    assert df.columns == ["lam", "gm_db", "pm_deg", "w_gm", "w_pm", "stable", "r1", "t1"]
    assert df["lam"][0] == pytest.approx(1e-4) and df["lam"][-1] == pytest.approx(1e-2)
    assert df["stable"].all()
    assert np.allclose(df["r1"].to_numpy(), df["t1"].to_numpy(), rtol=1e-9)
    row = df.filter(abs(df["lam"] - 0.0002) < 1e-12)
    m = gpc.margins(design(a=a), a, B, D["dt"])
    assert row["gm_db"][0] == pytest.approx(m.gm_db) and row["pm_deg"][0] == pytest.approx(m.pm_deg)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(a=[1.0, -1.5]), "unstable"),
        (dict(a=[0.0, 1.0]), "improper"),
        (dict(a=[]), "empty"),
        (dict(b=[]), "empty"),
        (dict(b=[0.0, 0.0]), "identically zero"),
        (dict(c=[1.0, -2.0]), "outside the unit circle"),
        (dict(n1=5, n2=4), "N2"),
        (dict(nu=0), "nu"),
        (dict(nu=13), "Nu"),
        (dict(n1=0), "n1"),
        (dict(lam=-1e-4), "λ"),
        (dict(lam=float("nan")), "λ"),
        (dict(n2=2.5), "integer"),
        (dict(a=[1.0, np.nan]), "not finite"),
    ],
)
def test_bad_input(kw, match):
    """Unstable or improper models, empty records, N2 < N1, Nu < 1, λ < 0 → ValueError."""
    args = dict(a=A, b=B, c=C, n1=1, n2=12, nu=1, lam=LAM) | kw
    with pytest.raises(ValueError, match=match):
        gpc.design(**args)


def test_singular_design_without_weight():
    """λ = 0 with moves the horizon cannot see (b delayed beyond N2) is singular → ValueError."""
    with pytest.raises(ValueError, match="singular"):
        gpc.design([1.0, -0.5], [0.0, 0.0, 1.0], [1.0], 1, 2, 2, 0.0)
