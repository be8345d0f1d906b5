//! Contour error estimation (thesis §1.3, (1.5)–(1.26), (2.20)–(2.23), (3.4)).
//!
//! Input: a reference tool path and an actual one, both as (C_L, u) per sample
//! (workpiece frame, mm, unit tool axis), sampled at the same instants.
//!
//! # Tool contact points
//! For every sample the feed vector `f` is estimated, then `n` by (1.16)
//! ([`ToolPose::normal`]) and `C_C` by (1.9) ([`Tool::cc_offset`]).
//! * [`Estimator::Thesis`]: `f` is the tangent of the C_L path, (1.10), with the
//!   displacement `s` of (1.11).
//! * [`Estimator::Exact`] (default): on the reference, `f` is the tangent of
//!   the estimated C_C path itself, a fixed point f → n (1.16) → C_C (1.9) →
//!   f = dC_C/ds, solved per sample by the secant method (bracketed fallback).
//!   It is solved in the normal plane of the (1.10) estimate, the plane (f, n);
//!   the transverse component of `f` (along `t = f ∧ n`) is kept from (1.10).
//!   Reason: a change β of f along t turns n by tan θt·β about f, which moves
//!   C_C by r·tan θt·β along t; a finite-difference tangent turns that into a
//!   new β of about 1.5·r·tan θt/h (h the sample spacing): the full iteration
//!   diverges whenever h < 1.5·r·tan θt (0.65 mm for r = 5 mm, 5°). In the
//!   (f, n) plane the loop gain is of order r·κ. This removes the bias of (1.10)
//!   — its error `−r κ sin θt` along n.
//!   The tangent is taken over chords of at least `min_chord` of C_L arc
//!   length (default 0.1 mm; on paths sampled more coarsely: the two previous
//!   vertices), see `Estim::pass`: with vertices a few µm apart (slow feed,
//!   stops at G1 vertices) a C_C error e across the path turns a consecutive-
//!   vertex tangent by e/h and moves the next contact point by r·e/h, and the
//!   fixed point locks onto spurious solutions (seen on a planned part: tilt
//!   recovered up to 66°, C_C jumps of 5 mm; 0.02 and 0.05 mm chords still fail
//!   there, 0.1…0.5 mm do not). Where vertices are skipped, a cubic over the
//!   same chords is used when its solution lies within `CUBIC_TOL` of the
//!   parabola's (third order on smooth paths; the parabola alone would move C_C
//!   by ~1 µm along the path), else the robust parabola.
//!   For toric/flat tools the contact point moves by (R − r)/sin θt per radian of
//!   feed error and the fixed point can be ill-posed; if it fails anywhere on a
//!   reference, the whole path uses (1.10) ([`ContourReference::estimator`]).
//!
//! The reference is causal (vertex by vertex); its first feeds (no history)
//! come from a backward pass over the first max(64 vertices, 64·`min_chord`)
//! of the path: vertex 0's, and those of all the vertices within `min_chord`
//! of arc length of vertex 0 (a path starting from rest has µm steps there:
//! with no chord of `min_chord` behind them the fixed point is ill-posed, see
//! `Estim::pass`). Where the backward pass fails (seen on a path starting on a
//! concave arc) the first few samples carry a start-up transient.
//!
//! # Actual contact points
//! The actual C_C is (1.9) with n from (1.16) for the *actual* tool axis u and
//! the *reference* feed f (of the chosen estimator) interpolated at the ε_L foot
//! point of the actual C_L on the reference C_L polyline (the vertex's own feed
//! within `min_step` of a vertex). Nothing is differentiated on the actual
//! path. Reason: a simulated C_L path moves by a few µm per sample at slow feed
//! and starts/stops with stick–slip; any feed estimated from its points is
//! noise, and through C_C = C_L + r(u − n) a feed error δ moves C_C by ~r·δ
//! (r = 5 mm: mm-size jumps at breakaway, mean |ε_C| 0.5 mm for ε_L 2 µm). The
//! direction in which the tool happens to move does not change where a tool
//! touching the part at that place touches it; the feed there is that of the
//! programmed path (what the CAM used to place u and the tilt). Differences
//! with an "own" feed are of order r·sin θt·(dε/ds), sub-µm for a path that
//! follows its reference. The estimate is causal (the current sample and the
//! reference only) and deterministic; a tool that follows the reference
//! exactly, with any lag, lands on reference vertices (λ = 0 or 1, exact
//! endpoint values) and gets exactly the reference contact points (ε_C = 0,
//! Fig 1.15; merged standstill samples: ≤ `min_step`). The ε_L match does not
//! depend on C_C, so there is no feedback between the C_C estimate and its
//! match. It lives in `step_cc`, the one function both the metric and the
//! searches call, so a search that evaluates a horizon from a snapshot of the
//! state computes bit for bit what the metric computes over the same samples.
//! (`max_feed_angle_deg` is no longer used.) Reference samples closer than
//! `min_step` to the previous one are an error, or, with `drop_standstill`,
//! merged into one polyline vertex (setpoints stand still at the start and the
//! end, and at every stop).
//!
//! # Contour errors
//! ε_C is the distance from the actual C_C to the reference C_C polyline by the
//! three regions of (1.18)–(1.20) (the clamped point-to-segment distance of the
//! locally closest segment is exactly that rule), signed by (1.21) with the
//! reference normal interpolated at the foot point (+ under-cut, − over-cut).
//! Before the first / after the last reference point the distance is to that
//! point. Matching, inside the reference window (2.21)–(2.22), amortised O(1)
//! per sample (`track`): local descent that moves forward while one of the
//! next 4 segments is closer (the next one also on a tie, e.g. at a shared
//! vertex or µm segments at a stop) and otherwise backward (2 segments); on
//! C_L from the previous sample's segment, re-started from the segment of the
//! sample index when that one is closer (a tracker left behind is pulled up);
//! on C_C from the ε_L segment (both polylines share the vertex numbering). A
//! fresh state's first match scans the whole window. ε_L (1.6) the same on the C_L polyline, ε_u (1.8) the angle
//! to the reference tool axis at the ε_L foot point, e_t (1.5) the distance to
//! the reference C_L of the same sample. Flank milling: C_H = C_L + H·u (1.22),
//! plane P (1.23) through the ε_L foot point spanned by the interpolated
//! reference u and (1.10) feed, ε_L, ε_H (1.24)–(1.25), ε_F = max (1.26).
//!
//! # Layout
//! * `tangent`: finite-difference tangents by chord length, unit-vector
//!   interpolation.
//! * `estimator`: [`Estimator`] and the reference contact points (the fixed
//!   point of the exact estimator).
//! * `reference`: [`ContourReference`], built once from the reference path.
//! * `polyline`: the C_L and C_C polylines and their foot-point trackers.
//! * `actual_contact`: [`ActualState`], the ε_L match, the actual C_C and its
//!   ε_C match (`step_cc`).
//! * `metric`: all errors of a sample and of a path ([`ContourResult`],
//!   [`ErrorStats`]).
//! * `search_sums`: Σ ε_C² of search candidates; `batch_group` its kernel for
//!   eight candidates at once, on the vector type of `simd_lane`.
//! * `tests`: the stage's tests and the frozen test-only oracle.

mod actual_contact;
mod batch_group;
mod cutter_bound;
mod estimator;
mod metric;
mod polyline;
mod reference;
mod search_sums;
mod simd_lane;
mod tangent;
#[cfg(test)]
mod tests;

pub use actual_contact::ActualState;
pub use cutter_bound::CUTTER_BOUND_TOLERANCE;
pub use estimator::{Contact, Estimator};
pub use metric::{contour_error_cl, ContourResult, ErrorStats, PointErrors};
pub use reference::ContourReference;
#[cfg(test)]
pub(crate) use reference::GivenContacts;

use crate::errors::{OgaError, Result};
pub use crate::tool::{Tool, ToolPose, V3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContourOptions {
    pub estimator: Estimator,
    /// N^b cap of (2.22): the window starts `window_back` samples before k (100).
    pub window_back: usize,
    /// The window ends `window_ahead` samples after k (100).
    pub window_ahead: usize,
    /// Reference C_L steps shorter than this (mm) are a standstill.
    pub min_step: f64,
    /// Exact estimator: shortest chord (C_L arc length, mm) of the finite
    /// difference giving the tangent of the reference C_C path (0: consecutive
    /// vertices, the behaviour before this option).
    pub min_chord: f64,
    /// Unused since the actual feed is the reference feed at the ε_L foot point
    /// (kept for compatibility; still validated).
    pub max_feed_angle_deg: f64,
    /// Merge reference standstill samples instead of rejecting them.
    pub drop_standstill: bool,
    /// Flank milling: H of (1.22), mm. `None`: point milling only.
    pub flank_height: Option<f64>,
}

impl Default for ContourOptions {
    fn default() -> Self {
        ContourOptions {
            estimator: Estimator::Exact,
            window_back: 100,
            window_ahead: 100,
            min_step: 1e-6,
            min_chord: DEFAULT_MIN_CHORD,
            max_feed_angle_deg: 45.0,
            drop_standstill: false,
            flank_height: None,
        }
    }
}

impl ContourOptions {
    fn validate(&self) -> Result<()> {
        if !(self.min_step.is_finite() && self.min_step > 0.0) {
            return Err(OgaError::input("min_step", format!("must be > 0 mm, got {}", self.min_step)));
        }
        if !(self.min_chord.is_finite() && self.min_chord >= 0.0) {
            return Err(OgaError::input("min_chord", format!("must be >= 0 mm, got {}", self.min_chord)));
        }
        if !(self.max_feed_angle_deg > 0.0 && self.max_feed_angle_deg <= 180.0) {
            return Err(OgaError::input(
                "max_feed_angle_deg",
                format!("must be in (0, 180], got {}", self.max_feed_angle_deg),
            ));
        }
        if let Some(h) = self.flank_height {
            if !h.is_finite() {
                return Err(OgaError::input("flank_height", "must be finite"));
            }
        }
        Ok(())
    }
}

/// Default `min_chord`, mm.
pub const DEFAULT_MIN_CHORD: f64 = 0.1;
