"""Type stubs of the Rust extension ``oga_rs._core`` (thin bindings)."""

from collections.abc import Sequence
from typing import Any, final

import numpy as np
import numpy.typing as npt

__version__: str

@final
class MachineCore:
    @staticmethod
    def from_toml_str(text: str) -> MachineCore: ...
    @staticmethod
    def mikron_ucp710() -> MachineCore: ...
    def to_toml_str(self) -> str: ...
    def with_values(self, values: Sequence[tuple[str, float]]) -> MachineCore: ...
    def with_settings(self, values: Sequence[tuple[str, bool | str]]) -> MachineCore: ...
    def with_friction_variant(self, variant: str) -> MachineCore: ...
    def limits_internal(self, axis: str) -> tuple[float, float, float]: ...
    def current_increment_limit(self, axis: str) -> float: ...

# --- drive simulation (rust/src/drive.rs) ---
def simulate_axes(
    machine: MachineCore,
    te: float,
    axes: Sequence[str],
    x_refs: Sequence[npt.NDArray[np.float64]],
    kp: Sequence[npt.NDArray[np.float64]],
    kf: Sequence[npt.NDArray[np.float64]],
    kg: Sequence[npt.NDArray[np.float64]],
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
    record_currents: bool = False,
) -> list[dict[str, npt.NDArray[np.float64]]]: ...
def velocity_step_response(
    machine: MachineCore,
    axis: str,
    amplitude: float,
    te: float,
    duration: float,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
) -> npt.NDArray[np.float64]: ...

# --- constraints (rust/src/constraints.rs) ---
def response_utilisation(
    machine: MachineCore,
    axis: str,
    te: float,
    x: npt.NDArray[np.float64],
    i_util: npt.NDArray[np.float64],
    di_abs: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]: ...

# --- toolpath readers' core steps (rust/src/plain_numbers.rs, rust/src/arc_rows.rs, rust/src/toolpath_checks.rs) ---
def plain_numbers(text: str, max_abs: float) -> list[float] | None: ...
def arc_rows(
    blocks: npt.NDArray[np.float64],
    arcs: npt.NDArray[np.float64],
    end_row: npt.NDArray[np.int64],
    steps: npt.NDArray[np.int64],
    cos_phi: npt.NDArray[np.float64],
    sin_phi: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]: ...
def toolpath_checks(
    xyz: npt.NDArray[np.float64],
    ijk: npt.NDArray[np.float64],
    free: npt.NDArray[np.bool_],
    unit_tolerance: float,
    duplicate_tolerance: float,
    reversal_cos: float | None = None,
) -> tuple[
    tuple[int | None, tuple[int, float] | None, tuple[int, float] | None],
    npt.NDArray[np.float64],
    npt.NDArray[np.bool_],
]: ...

# ---------------------------------------------------------------- linear (rust/src/bindings/linear.rs)
# Polynomials in q^-1 as float64 arrays; complex results as (real, imag).

_F64 = npt.NDArray[np.float64]

def linear_polymul(a: _F64, b: _F64) -> _F64: ...
def linear_series(num1: _F64, den1: _F64, num2: _F64, den2: _F64) -> tuple[_F64, _F64]: ...
def linear_with_integrator(num: _F64, den: _F64, te: float) -> tuple[_F64, _F64]: ...
def linear_lsim(num: _F64, den: _F64, u: _F64) -> _F64: ...
def linear_step_response(num: _F64, den: _F64, n: int) -> _F64: ...
def linear_impulse_response(num: _F64, den: _F64, n: int) -> _F64: ...
def linear_freqresp(num: _F64, den: _F64, dt: float, w: _F64) -> tuple[_F64, _F64]: ...
def linear_nichols(num: _F64, den: _F64, dt: float, w: _F64) -> tuple[_F64, _F64]: ...
def linear_roots(p: _F64) -> tuple[_F64, _F64]: ...
def linear_is_stable_poly(p: _F64) -> bool: ...
def linear_closed_loop_stable(num: _F64, den: _F64, k: float) -> bool: ...
def linear_margin(num: _F64, den: _F64, dt: float) -> tuple[float, float, float, float]: ...
def linear_max_gain(
    num: _F64, den: _F64, dt: float, gm_db: float, pm_deg: float, scale: float, step: float
) -> tuple[float, float, float, float, float, float, str]: ...
def linear_identify_arx(u: _F64, y: _F64, na: int, nb: int, delay: int) -> tuple[_F64, _F64]: ...
def linear_force_integrator(den: _F64, weights: _F64 | None = None) -> _F64: ...

# ---------------------------------------------------------------- gpc (rust/src/bindings/gpc.rs)
# An RST controller crosses as one tuple (r, s, t, t_first_power).
_Rst = tuple[_F64, _F64, _F64, int]

_GpcSpec = tuple[_F64, _F64, _F64, int, int, int]
"""A GPC design problem: A, B, C (coefficients in q⁻¹), N1, N2, Nu."""

def gpc_design(spec: _GpcSpec, lam: float) -> tuple[_F64, _F64, _F64, int, _F64, int]: ...
def gpc_loop_tf(rst: _Rst, a: _F64, b: _F64) -> tuple[_F64, _F64]: ...
def gpc_margins(rst: _Rst, a: _F64, b: _F64, dt: float, k_global: float) -> tuple[float, float, float, float, bool]: ...
def gpc_closed_loop_stable(rst: _Rst, a: _F64, b: _F64, k_global: float) -> bool: ...
def gpc_simulate(
    rst: _Rst,
    a: _F64,
    b: _F64,
    w: _F64,
    k_global: float = 1.0,
    d_in: _F64 | None = None,
) -> tuple[_F64, _F64]: ...
def gpc_lambda_sweep(
    spec: _GpcSpec, lams: _F64, dt: float
) -> tuple[_F64, _F64, _F64, _F64, _F64, npt.NDArray[np.bool_], _F64, _F64]: ...

# --- kinematics (rust/src/bindings/kinematics.rs) ---------------------------
def ikt(
    machine: MachineCore,
    cl_u: npt.NDArray[np.float64],
    previous: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.float64]:
    """(N, 6) [x, y, z, i, j, k] (mm) -> (N, 5) [X, Y, Z, A, C] (mm, deg)."""

def fkt(machine: MachineCore, q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(N, 5) [X, Y, Z, A, C] (mm, deg) -> (N, 6) [x, y, z, i, j, k]."""

# --- feedrate planning (rust/src/bindings/feedrate.rs) ----------------------
def plan(
    machine: MachineCore,
    cl_u: npt.NDArray[np.float64],
    feed: npt.NDArray[np.float64],
    programmed: float,
    te: float | None = None,
    margin: float = 0.98,
    max_iterations: int = 80,
    interpolation: str = "spline",
    tolerance: float | None = None,
    corner_deg: float | None = None,
    axis_tolerance_deg: float | None = None,
    method: str = "auto",
    motion: npt.NDArray[np.uint8] | None = None,
    joints: npt.NDArray[np.float64] | None = None,
    flips: str = "error",
    path_tolerance: float | None = None,
    axis_gate_deg: float | None = None,
    clearance: float | None = None,
) -> dict[str, Any]:
    """Keys: t, s, q (n, 5), feed (m/min), motion (n,) codes (0 feed, 1
    rapid, 2 retract), n_samples, te, cycle_time, lower_bound_time,
    filter_time, iterations, path_length, stops, peaks (5, 3), limits (5, 3),
    interpolation, max_deviation (mm), max_axis_deviation (deg),
    linear_segments, corners, sections, lp_sections, cutting_cl_deviation /
    non_cutting_cl_deviation (mm) and _cl_row, cutting_axis_deviation /
    non_cutting_axis_deviation (deg) and _axis_row, retracts, rotary_moves.
    `method`: "auto" (jerk-limited LP and FIR candidates per section, the
    fastest verified one kept) or "fir" (FIR candidates only).
    `interpolation`: "spline" (default) or "linear"; `tolerance` mm,
    `corner_deg` and `axis_tolerance_deg` deg (spline only). `motion` per
    block (0 feed, 1 rapid), `joints` (n, 2) a joint program's A, C (deg),
    `flips` "error" or "retract", `path_tolerance` mm and `axis_gate_deg` deg
    (the gate on cutting samples), `clearance` mm (the retract)."""

def axis_utilisation(
    machine: MachineCore,
    q: npt.NDArray[np.float64],
    te: float,
    at_rest: bool = True,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(peaks (5, 3), limits (5, 3)): |v|, |a|, |j| by (2.30), mm or deg per s^n."""

# --- contour error (rust/src/bindings/contour.rs) ---------------------------
def tool_kind(kind: str, big_r: float, r: float) -> str:
    """Checks a tool (kind, radii in mm) and returns the kind's canonical name."""

@final
class ContourReference:
    """Reference path with precomputed contact points and normals (mm, deg)."""

    def __new__(
        cls,
        ref_clu: npt.NDArray[np.float64],
        tool_kind: str,
        tool_big_r: float,
        tool_r: float,
        tilt_deg: float,
        yaw_deg: float,
        estimator: str = "exact",
        window_back: int = 100,
        window_ahead: int = 100,
        min_step: float = 1e-6,
        min_chord: float = ...,  # DEFAULT_MIN_CHORD = 0.1 mm in the core
        max_feed_angle_deg: float = 45.0,
        drop_standstill: bool = False,
        flank_height: float | None = None,
        cutting: npt.NDArray[np.bool_] | None = None,
    ) -> ContourReference: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def n_not_converged(self) -> int: ...
    @property
    def estimator(self) -> str: ...
    @property
    def n_non_cutting(self) -> int: ...
    def cutter_bounds(self, act_clu: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
    def contacts(self) -> dict[str, npt.NDArray[np.float64]]: ...
    def evaluate(self, act_clu: npt.NDArray[np.float64]) -> dict[str, npt.NDArray[np.float64]]: ...
    def sum_sq_batch(
        self,
        candidates: npt.NDArray[np.float64],
        history: npt.NDArray[np.float64] | None = None,
        start_segment: int = 0,
        start_sample: int = 0,
    ) -> npt.NDArray[np.float64]: ...

# --- admissible ranges (rust/src/bindings/admissible.rs) ---
def kf_max(
    machine: MachineCore,
    axis: str,
    te: float,
    x_ref: npt.NDArray[np.float64],
    kp_values: npt.NDArray[np.float64],
    kf_step: float,
    kf_limit: float,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
    search: str = "bisect",
) -> tuple[float, dict[str, Any]]: ...
def global_gain_max(kp_max: float, kf_max: float, kp_star: float, kf_star: float) -> float: ...

# --- RST position controller in the nonlinear drive (rust/src/bindings/drive.rs) ---
def simulate_axes_rst(
    machine: MachineCore,
    te: float,
    axes: list[str],
    x_refs: list[npt.NDArray[np.float64]],
    rst_r: list[npt.NDArray[np.float64]],
    rst_s: list[npt.NDArray[np.float64]],
    rst_t: list[npt.NDArray[np.float64]],
    t_first_power: list[int],
    kg: list[npt.NDArray[np.float64]],
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
) -> list[dict[str, npt.NDArray[np.float64]]]: ...

# --- progress and cancellation of the searches (rust/src/progress.rs) ---
def progress() -> tuple[int, int]: ...
def cancel() -> None: ...

# --- searches (rust/src/oga.rs, best_fixed.rs, optimise.rs) ---
EXHAUSTIVE_LIMIT: int
"""oga::EXHAUSTIVE_LIMIT: combinations per decision enumerated by "auto"."""
COMBINATIONS: list[str]
TOOL_KINDS: list[str]
"""oga::Combination::NAMES."""
FIXED_EXHAUSTIVE_LIMIT: int
"""best_fixed::FIXED_EXHAUSTIVE_LIMIT."""
FIXED_COARSE_LIMIT: int
"""best_fixed::FIXED_COARSE_LIMIT."""
FIXED_STARTS: int
"""best_fixed::FIXED_STARTS: spread starts of the coarse descent."""
PAIR_SCREEN_TOP: int
"""oga::PAIR_SCREEN_TOP: pair moves evaluated exactly after the linearised screen."""

def search_oga(
    machine: MachineCore,
    reference: ContourReference,
    te: float,
    joints_ref: npt.NDArray[np.float64],
    axes: Sequence[str],
    tuned: Sequence[str],
    initial: npt.NDArray[np.float64],
    kp_range: npt.NDArray[np.float64],
    kf_range: npt.NDArray[np.float64],
    kg_range: npt.NDArray[np.float64],
    lambdas: npt.NDArray[np.float64],
    p0: int,
    t0: float,
    method: str,
    horizon: int = 25,
    starts: Sequence[int] = ...,
    k_l: float = 0.3,
    brute_force: bool = False,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
    rst: Sequence[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], int]] | None = None,
    combination: str = "auto",
    exhaustive_limit: int = ...,
    pairs: bool = True,
    pair_screen: int = ...,
    gap_check: bool = False,
) -> dict[str, Any]:
    """OGA(a) (method "a", horizon `starts`) or OGA(b) (method "b", `horizon`). Keys: kp, kf, kg, x
    (lists of per-axis arrays), simulated_candidates, evaluated_combinations, infeasible_hold_instants,
    decisions, total_cost, exhaustive_decisions, descent_decisions, descent_sweeps, gap (with
    `gap_check`: (sample, hold, chosen, exhaustive) costs per descent decision). `combination`:
    "auto" (exhaustive up to `exhaustive_limit` combinations per decision, default the core's
    oga::EXHAUSTIVE_LIMIT, block-coordinate
    descent over the axes above), "exhaustive" or "descent"; `pair_screen` (default the core's
    oga::PAIR_SCREEN_TOP): the descent's two-axis moves evaluated exactly per pair phase after a
    linearised screen, 0 for every pair block exactly. With `rst` (one (r, s, t, t_first_power) per axis) the axes run the RST
    position controller with K^global after it (only tuned "global"/"none"; kp, kf come back 0)."""

def search_best_fixed(
    machine: MachineCore,
    reference: ContourReference,
    te: float,
    joints_ref: npt.NDArray[np.float64],
    axes: Sequence[str],
    kp_range: npt.NDArray[np.float64],
    kf_range: npt.NDArray[np.float64],
    reference_gains: npt.NDArray[np.float64],
    dkp: float = 0.1,
    dkf: float = 0.01,
    coarse_kp: int = 5,
    coarse_kf: int = 10,
    exhaustive_limit: int = ...,
    coarse_limit: int = ...,
    starts: int = ...,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
) -> dict[str, Any]:
    """Keys: kp, kf (per axis), metric (mm), method, grid_sizes, admissible_sizes, simulations, evaluations, sweeps."""

def search_optimise(
    machine: MachineCore,
    reference: ContourReference,
    te: float,
    joints_ref: npt.NDArray[np.float64],
    s: Sequence[float],
    axes: Sequence[str],
    tuned: Sequence[str],
    warm: Sequence[npt.NDArray[np.float64]],
    kp_range: npt.NDArray[np.float64],
    kf_range: npt.NDArray[np.float64],
    kg_range: npt.NDArray[np.float64],
    knots: int = 100,
    placement: str = "time",
    transition: int = 6,
    reversal_knots: int = 8,
    reversal_spacing: int = 3,
    step: float = 0.1,
    min_step: float = 1e-4,
    max_evaluations: int = 200_000,
    refine: int = 0,
    refine_fraction: float = 1.0,
    min_gap: int = 2,
    stages: int = 3,
    level_step: float = 0.5,
    early_min_step: float = 3e-3,
    stage_step: float = 0.5,
    expand: float = 1.0,
    screen: float = 1e-6,
    rule: str = "per_sample",
    neighbourhood: int = 2,
    objective: str = "mean_abs",
    smooth: float = 0.0,
    friction: bool = True,
    saturate_current: bool = True,
    gravity: bool = True,
) -> dict[str, Any]:
    """Keys: kp, kf, kg, x (per axis), knot_axes, knot_which, knot_samples, knot_values (offsets) per
    optimised gain, initial_metric, metric, evaluations, iterations, accepted, inadmissible, violated (rejected trials
    per first violated constraint v, a, j, i, di), levels,
    history, memory (drive-memory statistics in samples: rejoined, to_end, min, median, p95, max,
    mean, mean_window)."""
