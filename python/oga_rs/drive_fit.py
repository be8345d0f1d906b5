"""Fitting the drive model's parameters to measured velocity-loop traces.

The model fitted is the package's own nonlinear drive (``rust/src/drive.rs``:
PI velocity loop on a delayed speed actual value, PI current loop, RL motor,
mechanics with friction (A.9)), run through the same core the simulations use.

* :func:`velocity_command_response`: the drive's response to a velocity
  command sequence with the position loop open (the identification experiment
  of Ch.3 §1.2, generalised to any command, sampled at the trace's period).
* :func:`fit_velocity_loop`: velocity-PI gain and integral time and current-PI
  gain by Levenberg-Marquardt on the simulated responses (log parameters,
  forward-difference Jacobian), for each speed-feedback dead time of a grid of
  velocity-loop periods; the dead time with the smallest residual is kept.
* :func:`fit_friction`: the law (A.9) from the steady currents of a
  constant-velocity sweep: i = sgn(V)(a·e^{b|V|} + c·e^{d|V|}) + i_g, by
  variable projection (a, c, i_g linear least squares for each b, d; b, d by a
  grid then Nelder-Mead); i_0 = a + c, the law's value at V = 0± (Table A.1).

Units: velocities m/min (rotary rpm), currents A, time s; the PI gains in the
machine file's units (velocity PI A per rad/s of motor speed, current PI V/A).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from . import _core
from .machine import Machine
from .traces import Trace

#: Longest speed-feedback dead time the drive core holds, velocity-loop periods (rust/src/machine.rs).
MAX_FEEDBACK_DELAY_STEPS = 32

__all__ = [
    "FrictionFit",
    "LoopFit",
    "fit_friction",
    "fit_velocity_loop",
    "friction_current",
    "steady_points",
    "velocity_command_response",
]


def _to_internal(machine: Machine, axis: str) -> float:
    """m/min -> mm/s (linear) or rpm -> deg/s (rotary)."""
    return 360.0 / 60.0 if machine.axis(axis)["kind"] == "rotary" else 1000.0 / 60.0


def _velocity_mode(core: _core.MachineCore, tv: float) -> _core.MachineCore:
    # The velocity command enters the velocity loop as a step (no fine
    # interpolation ramp): one velocity-loop period of ramp is a step.
    return core.with_values([("machine.fine_interpolation_time", tv)])


def velocity_command_response(
    machine: Machine,
    axis: str,
    te: float,
    command: np.ndarray,
    *,
    saturate_current: bool = True,
) -> dict[str, np.ndarray]:
    """The drive's response to a velocity command sequence, position loop open.

    ``command[k]`` acts from sample k to sample k+1 (a step into the velocity
    loop); the axis starts at rest at position 0, so ``command[0]`` must be 0.

    Parameters
    ----------
    machine : Machine
        The machine (its drive model, friction (A.9) on).
    axis : str
        The axis.
    te : float
        Sampling period, s (a multiple of the velocity-loop period).
    command : numpy.ndarray
        Velocity commands, m/min (rotary rpm).
    saturate_current : bool
        Clamp the current reference to f(V_m)/K_t (2.36), as the drive does.

    Returns
    -------
    dict of str to numpy.ndarray
        ``velocity`` (mean over each sample, position difference; m/min or
        rpm, 0 at sample 0), ``current`` (A, at the sample instants) and
        ``position`` (mm or deg), one value per command sample.
    """
    return _response(machine, _velocity_mode(machine._core, _tv(machine)), axis, te, command, saturate_current)


def _response(
    machine: Machine, core: _core.MachineCore, axis: str, te: float, command: np.ndarray, saturate_current: bool = True
) -> dict[str, np.ndarray]:
    """:func:`velocity_command_response` on a core already in velocity mode (the fit's inner loop)."""
    command = np.asarray(command, dtype=np.float64)
    if command.size and command[0] != 0.0:
        raise ValueError(f"`command` at row 0: the record must start at rest (command 0), got {command[0]}")
    scale = _to_internal(machine, axis)
    x_ref = np.concatenate([[0.0], np.cumsum(command[1:] * scale * te)])
    n = x_ref.size
    (r,) = _core.simulate_axes(
        core,
        float(te),
        [axis],
        [np.ascontiguousarray(x_ref)],
        [np.zeros(n)],
        [np.ones(n)],
        [np.ones(n)],
        friction=True,
        saturate_current=saturate_current,
        gravity=True,
        record_currents=True,
    )
    per = int(round(te / _period(machine, "current_loop_period")))
    current = r["current"][::per][:n]
    return {"velocity": r["vel"] / scale, "current": np.ascontiguousarray(current), "position": r["x"]}


def _period(machine: Machine, name: str) -> float:
    # Machine.data re-parses the TOML; the loop periods are in the cached copy.
    return float(machine._data["machine"][name])


def _tv(machine: Machine) -> float:
    return _period(machine, "velocity_loop_period")


class LoopFit(NamedTuple):
    """Velocity-loop parameters fitted to step records.

    Attributes
    ----------
    kp : float
        Velocity-PI gain, A per rad/s of motor speed.
    ti : float
        Velocity-PI integral time, s.
    current_kp : float
        Current-PI gain, V/A.
    feedback_delay : float
        Speed-feedback dead time, s (a whole number of velocity-loop periods).
    velocity_rms : list of float
        Per record: RMS of measured − model velocity over the step amplitude (unitless).
    current_rms : list of float or None
        Per record with a current column: RMS of measured − model current over
        the record's peak current (unitless); None without one.
    cost_by_delay : dict of int to float
        The least-squares cost at each dead time tried (velocity-loop periods).
    relative_std : tuple of float
        Linearised standard errors of ``kp``, ``ti``, ``current_kp`` relative
        to their values (unitless; from the residual variance and the
        Jacobian at the optimum, white noise assumed).
    model : list of dict
        The fitted model's responses per record (see :func:`velocity_command_response`).
    """

    kp: float
    ti: float
    current_kp: float
    feedback_delay: float
    velocity_rms: list[float]
    current_rms: list[float | None]
    cost_by_delay: dict[int, float]
    relative_std: tuple[float, float, float]
    model: list[dict[str, np.ndarray]]


def _jacobian(residual: Callable[[np.ndarray], np.ndarray], x: np.ndarray, r: np.ndarray, h: float) -> np.ndarray:
    jac = np.empty((r.size, x.size))
    for j in range(x.size):
        xp = x.copy()
        xp[j] += h
        jac[:, j] = (residual(xp) - r) / h
    return jac


def _standard_errors(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Linearised standard errors of least-squares parameters: s²(JᵀJ)⁻¹, s² = SSE/(N − p)."""
    n, k = jac.shape
    s2 = float(r @ r) / max(n - k, 1)
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full(k, np.inf)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


def _levenberg_marquardt(
    residual: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, *, iters: int = 40, h: float = 1e-4
) -> tuple[np.ndarray, float]:
    """Minimise ||residual(x)||² from x0 (deterministic, forward differences)."""
    x = np.array(x0, dtype=np.float64)
    r = residual(x)
    cost = float(r @ r)
    lam = 1e-2
    for _ in range(iters):
        jac = _jacobian(residual, x, r, h)
        g = jac.T @ r
        a = jac.T @ jac
        improved = False
        for _ in range(8):
            step = np.linalg.solve(a + lam * np.diag(np.diag(a) + 1e-12), -g)
            xn = x + np.clip(step, -1.0, 1.0)
            rn = residual(xn)
            cn = float(rn @ rn)
            if cn < cost:
                improved = True
                rel = (cost - cn) / max(cost, 1e-300)
                x, r, cost = xn, rn, cn
                lam = max(lam / 3.0, 1e-9)
                break
            lam *= 4.0
        if not improved or rel < 1e-9:
            break
    return x, cost


def fit_velocity_loop(
    machine: Machine,
    axis: str,
    records: Sequence[Trace],
    *,
    delays: Sequence[int] | None = None,
    current_weight: float = 1.0,
) -> LoopFit:
    """Fit the velocity PI, current-PI gain and speed-feedback dead time to step records.

    Every record is simulated with its own command sequence
    (:func:`velocity_command_response`); the residual stacks, per record,
    (measured − model velocity)/amplitude and, where a current column is
    present, ``current_weight``·(measured − model current)/peak current. The
    start is the machine's own values (a wrong start is fine: see
    ``tests/test_identify.py``); the inertia, torque constant, motor R, L and
    the current-PI integral time stay the machine's (only the products with
    them are identifiable from a velocity trace).

    Parameters
    ----------
    machine : Machine
        The base machine: start values, fixed motor and mechanics, friction.
    axis : str
        The axis.
    records : sequence of Trace
        Step records with ``command`` and ``velocity`` (m/min or rpm),
        optionally ``current`` (A), all at one sampling period.
    delays : sequence of int, optional
        Dead times to try, velocity-loop periods (default 0..16, extended
        one by one while the best is the largest tried, up to 32).
    current_weight : float
        Weight of the current residuals (unitless).

    Returns
    -------
    LoopFit
        The fitted values, the fit RMS per record and the model responses.
    """
    if not records:
        raise ValueError("no step record given")
    te = records[0].te
    for rec in records[1:]:
        if abs(rec.te - te) > 1e-9 * te:
            raise ValueError(f"{rec.name}: sampled at {rec.te:g} s, the first step record at {te:g} s (use one period)")
    tv = _tv(machine)
    if abs(te / tv - round(te / tv)) > 1e-6 or round(te / tv) < 1:
        raise ValueError(
            f"{records[0].name}: sampling period {te:g} s is not a multiple of the velocity-loop period {tv:g} s"
        )
    a = machine.axis(axis)
    names = (f"axes.{axis}.velocity_pi.kp", f"axes.{axis}.velocity_pi.ti", f"axes.{axis}.current_pi.kp")
    x0 = np.log([a["velocity_pi"]["kp"], a["velocity_pi"]["ti"], a["current_pi"]["kp"]])
    base = _velocity_mode(machine._core, tv)
    delay_key = f"axes.{axis}.velocity_pi.feedback_delay"
    amps = [max(float(np.max(np.abs(r.columns["command"]))), 1e-12) for r in records]
    ipeaks = [max(float(np.max(np.abs(r.columns["current"]))), 1e-12) if r.has("current") else None for r in records]

    def model_of(core) -> list[dict[str, np.ndarray]]:
        return [_response(machine, core, axis, te, r.columns["command"]) for r in records]

    def residual_of(core) -> np.ndarray:
        parts = []
        for rec, amp, ip, mod in zip(records, amps, ipeaks, model_of(core)):
            parts.append((rec.columns["velocity"] - mod["velocity"]) / amp)
            if ip is not None:
                parts.append(current_weight * (rec.columns["current"] - mod["current"]) / ip)
        return np.concatenate(parts) / np.sqrt(sum(p.size for p in parts))

    costs: dict[int, float] = {}
    best: tuple[float, int, np.ndarray, Callable[[np.ndarray], np.ndarray]] | None = None
    # Default grid 0..16 periods (2 ms at 125 µs), extended while the best
    # dead time sits on its upper edge (up to the core's history length).
    queue = list(delays) if delays is not None else list(range(17))
    while queue:
        d = queue.pop(0)
        core_d = base.with_values([(delay_key, d * tv)])

        def residual(logp: np.ndarray, core_d=core_d) -> np.ndarray:
            try:
                core = core_d.with_values(list(zip(names, map(float, np.exp(logp)))))
            except ValueError:
                return np.full(sum(r.n * (2 if r.has("current") else 1) for r in records), 1e3)
            res = residual_of(core)
            return res if np.all(np.isfinite(res)) else np.full(res.size, 1e3)

        x, cost = _levenberg_marquardt(residual, x0)
        costs[int(d)] = cost
        if best is None or cost < best[0]:
            best = (cost, int(d), x, residual)
        if delays is None and not queue and best[1] == d and d < MAX_FEEDBACK_DELAY_STEPS:
            queue.append(d + 1)
    assert best is not None
    _, d, x, _ = best
    p = np.exp(x)
    residual_best = best[3]
    r_best = residual_best(x)
    # Parameters are fitted as logarithms: their standard errors are relative errors.
    s_kp, s_ti, s_ckp = map(float, _standard_errors(_jacobian(residual_best, x, r_best, 1e-5), r_best))
    rel_std = (s_kp, s_ti, s_ckp)
    core = base.with_values([(delay_key, d * tv), *zip(names, map(float, p))])
    model = model_of(core)
    vr = [
        float(np.sqrt(np.mean((r.columns["velocity"] - m["velocity"]) ** 2)) / amp)
        for r, m, amp in zip(records, model, amps)
    ]
    cr = [
        None if ip is None else float(np.sqrt(np.mean((r.columns["current"] - m["current"]) ** 2)) / ip)
        for r, m, ip in zip(records, model, ipeaks)
    ]
    return LoopFit(float(p[0]), float(p[1]), float(p[2]), d * tv, vr, cr, costs, rel_std, model)


def friction_current(params: Sequence[float] | np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sliding friction current (A.9) plus a constant load, at velocity ``v``.

    Parameters
    ----------
    params : sequence of float or numpy.ndarray
        ``a`` (A), ``b`` (per m/min), ``c`` (A), ``d`` (per m/min) and
        optionally ``i_g`` (A, constant load such as gravity).
    v : numpy.ndarray
        Velocities, m/min (rotary rev/min), nonzero.

    Returns
    -------
    numpy.ndarray
        sgn(V)(a·e^{b|V|} + c·e^{d|V|}) + i_g, A.
    """
    a, b, c, d = params[:4]
    ig = params[4] if len(params) > 4 else 0.0
    v = np.asarray(v, dtype=np.float64)
    av = np.abs(v)
    return np.sign(v) * (a * np.exp(b * av) + c * np.exp(d * av)) + ig


class FrictionFit(NamedTuple):
    """The friction law (A.9) fitted to a constant-velocity sweep.

    Attributes
    ----------
    a, b, c, d : float
        (A.9) parameters: a, c in A; b, d per m/min (rotary per rev/min).
    i0 : float
        Static friction current a + c, A.
    gravity_current : float
        Constant load current i_g (same sign both directions), A.
    velocity, current : numpy.ndarray
        The steady points: mean velocity (m/min or rpm) and mean current (A)
        of each plateau.
    rms : float
        RMS of measured − fitted steady current, A.
    std : tuple of float
        Linearised standard errors of a, b, c, d, i_g (units of each), from
        the residual variance and the Jacobian at the optimum.
    """

    a: float
    b: float
    c: float
    d: float
    i0: float
    gravity_current: float
    velocity: np.ndarray
    current: np.ndarray
    rms: float
    std: tuple[float, float, float, float, float]


def steady_points(
    trace: Trace, *, min_plateau: float = 0.05, settle_fraction: float = 0.5, min_speed: float | None = None
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Steady (velocity, current) points of a constant-velocity sweep.

    A plateau is a run of samples with one command value lasting at least
    ``min_plateau``; its first ``settle_fraction`` is dropped (the velocity loop
    settling) and the rest averaged. Plateaus at standstill are skipped.

    Parameters
    ----------
    trace : Trace
        ``command``, ``velocity`` (m/min or rpm) and ``current`` (A).
    min_plateau : float
        Shortest plateau, s.
    settle_fraction : float
        Fraction of each plateau dropped before averaging (unitless).
    min_speed : float, optional
        Plateaus with |command| below this are skipped (default: 1e-6 of the
        largest command), m/min or rpm.

    Returns
    -------
    velocity : numpy.ndarray
        Mean velocity per plateau, m/min or rpm.
    current : numpy.ndarray
        Mean current per plateau, A.
    windows : list of (int, int)
        First and one-past-last row of each averaging window.
    """
    cmd = trace.columns["command"]
    n_min = max(4, int(round(min_plateau / trace.te)))
    edges = np.flatnonzero(np.diff(cmd) != 0.0) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [cmd.size]])
    floor = 1e-6 * float(np.max(np.abs(cmd))) if min_speed is None else float(min_speed)
    vs, cs, wins = [], [], []
    for s, e in zip(starts, ends):
        if e - s < n_min or abs(cmd[s]) <= floor:
            continue
        w0 = s + int((e - s) * settle_fraction)
        vs.append(float(np.mean(trace.columns["velocity"][w0:e])))
        cs.append(float(np.mean(trace.columns["current"][w0:e])))
        wins.append((int(w0), int(e)))
    return np.array(vs), np.array(cs), wins


def _nelder_mead(f, x0: np.ndarray, step: np.ndarray, iters: int = 400, tol: float = 1e-14) -> np.ndarray:
    n = x0.size
    simplex = [x0] + [x0 + step[i] * np.eye(n)[i] for i in range(n)]
    values = [f(x) for x in simplex]
    for _ in range(iters):
        order = np.argsort(values)
        simplex = [simplex[i] for i in order]
        values = [values[i] for i in order]
        if values[-1] - values[0] < tol * (1.0 + abs(values[0])):
            break
        centroid = np.mean(simplex[:-1], axis=0)
        xr = centroid + (centroid - simplex[-1])
        fr = f(xr)
        if fr < values[0]:
            xe = centroid + 2.0 * (centroid - simplex[-1])
            fe = f(xe)
            simplex[-1], values[-1] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < values[-2]:
            simplex[-1], values[-1] = xr, fr
        else:
            xc = centroid + 0.5 * (simplex[-1] - centroid)
            fc = f(xc)
            if fc < values[-1]:
                simplex[-1], values[-1] = xc, fc
            else:
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex[1:]]
                values = [values[0]] + [f(x) for x in simplex[1:]]
    return simplex[int(np.argmin(values))]


def fit_friction(velocity: np.ndarray, current: np.ndarray, *, name: str = "sweep") -> FrictionFit:
    """Fit (A.9) with a constant load to steady (velocity, current) points.

    Parameters
    ----------
    velocity : numpy.ndarray
        Steady velocities, m/min (rotary rev/min), both signs.
    current : numpy.ndarray
        Steady currents, A.
    name : str
        Label in error messages.

    Returns
    -------
    FrictionFit
        a, b, c, d, i0 = a + c, i_g and the fit RMS (A).
    """
    v = np.asarray(velocity, dtype=np.float64)
    i = np.asarray(current, dtype=np.float64)
    pos, neg = int(np.sum(v > 0)), int(np.sum(v < 0))
    if pos < 3 or neg < 3:
        raise ValueError(
            f"{name}: the friction law needs at least 3 steady speeds in each direction, got {pos} positive and {neg} negative"
        )
    av, s = np.abs(v), np.sign(v)
    vmax = float(np.max(av))

    def solve(bd: np.ndarray) -> tuple[np.ndarray, float]:
        b, d = bd
        m = np.column_stack([s * np.exp(b * av), s * np.exp(d * av), np.ones_like(v)])
        coef, *_ = np.linalg.lstsq(m, i, rcond=None)
        r = m @ coef - i
        return coef, float(r @ r)

    def cost(bd: np.ndarray) -> float:
        # b > d orders the two exponentials (the law is symmetric in swapping them).
        if bd[0] <= bd[1] or abs(bd[0]) * vmax > 50 or abs(bd[1]) * vmax > 50:
            return 1e30
        return solve(bd)[1]

    # Grid in the decay scales seen over the speed range, then Nelder-Mead.
    bs = np.linspace(-3.0, 3.0, 25) / vmax
    ds = -np.geomspace(0.3, 40.0, 30) / vmax
    best = min(((cost(np.array([b, d])), b, d) for b in bs for d in ds), key=lambda t: t[0])
    x = _nelder_mead(cost, np.array(best[1:]), np.array([0.1, 0.3]) / vmax)
    coef, sse = solve(x)
    a, c, ig = map(float, coef)
    theta = np.array([a, x[0], c, x[1], ig])

    def resid(th: np.ndarray) -> np.ndarray:
        return friction_current(th, v) - i

    r = resid(theta)
    s_a, s_b, s_c, s_d, s_ig = map(float, _standard_errors(_jacobian(resid, theta, r, 1e-7), r))
    return FrictionFit(
        a, float(x[0]), c, float(x[1]), a + c, ig, v, i, float(np.sqrt(sse / v.size)), (s_a, s_b, s_c, s_d, s_ig)
    )
