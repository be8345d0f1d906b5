//! Tool geometry and tool positioning (thesis §1.2.1–1.2.2, (1.1)–(1.4), (1.9),
//! (1.12)–(1.17)).
//!
//! Conventions (all lengths mm, vectors in the workpiece frame):
//! - `f` unit feed vector, `n` unit surface normal (pointing out of the material,
//!   towards the tool), `t = f ∧ n` the transverse vector.
//! - The tool axis `u` is `n` tilted by θt towards `m`, where `m = R_n(θn)·f` is
//!   the feed vector turned by the yaw θn about `n` ((1.12)–(1.13)):
//!   `u = cos θt · n + sin θt · m`, which is exactly what (1.16) states
//!   (`n·f = 0`, `n·u = cos θt`, `m·u = sin θt`).
//! - Toric tool: `R` is the outer (catalogue) radius and `r` the corner radius,
//!   0 < r ≤ R. The corner-circle centre is at `R − r` from the axis, so the
//!   `R·v` term of (1.2) uses `R − r`: with r = R it is the ball (1.1), with r → 0
//!   the cylindrical tool (1.4). (The thesis writes `R·v`, calling R the "large
//!   radius"; read literally with R the outer radius, (1.2) would not reduce to
//!   (1.1) at r = R. This is the project's reading.)

use std::str::FromStr;

use crate::errors::{OgaError, Result};

pub type V3 = [f64; 3];

#[inline(always)]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline(always)]
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
#[inline(always)]
pub fn axpy(a: V3, s: f64, b: V3) -> V3 {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}
/// `a / |a|`, or `None` when `|a|` is below `tiny`.
#[inline(always)]
pub fn unit(a: V3, tiny: f64) -> Option<V3> {
    let l = norm(a);
    if l > tiny && l.is_finite() {
        Some(scale(a, 1.0 / l))
    } else {
        None
    }
}

/// The tool families of Fig 1.3 by name: "ball", "toric", "flat" (also
/// "cylindrical").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToolKind {
    Ball,
    Toric,
    Flat,
}

impl ToolKind {
    /// The canonical names, as [`ToolKind::as_str`] gives them.
    pub const NAMES: [&'static str; 3] = ["ball", "toric", "flat"];

    pub fn as_str(self) -> &'static str {
        match self {
            ToolKind::Ball => "ball",
            ToolKind::Toric => "toric",
            ToolKind::Flat => "flat",
        }
    }
}

impl FromStr for ToolKind {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<ToolKind> {
        match s {
            "ball" => Ok(ToolKind::Ball),
            "toric" => Ok(ToolKind::Toric),
            "flat" | "cylindrical" => Ok(ToolKind::Flat),
            _ => Err(OgaError::input("tool", format!("unknown tool kind {s:?} (expected ball, toric or flat)"))),
        }
    }
}

/// The three tool families of Fig 1.3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tool {
    /// Hemispheric (ball-end) tool of radius `r`, (1.1).
    Ball { r: f64 },
    /// Toric (bull-nose) tool, outer radius `big_r`, corner radius `r`, (1.2)–(1.3).
    Toric { big_r: f64, r: f64 },
    /// Cylindrical (flat-end) tool of radius `big_r`, (1.4).
    Flat { big_r: f64 },
}

impl Tool {
    pub fn ball(r: f64) -> Result<Tool> {
        Tool::Ball { r }.validated()
    }
    pub fn toric(big_r: f64, r: f64) -> Result<Tool> {
        Tool::Toric { big_r, r }.validated()
    }
    pub fn flat(big_r: f64) -> Result<Tool> {
        Tool::Flat { big_r }.validated()
    }
    /// The tool of family `kind` from its outer radius `big_r` (toric, flat)
    /// and corner radius `r` (ball, toric), mm; the other radius is ignored.
    pub fn of_kind(kind: ToolKind, big_r: f64, r: f64) -> Result<Tool> {
        match kind {
            ToolKind::Ball => Tool::ball(r),
            ToolKind::Toric => Tool::toric(big_r, r),
            ToolKind::Flat => Tool::flat(big_r),
        }
    }
    pub fn kind(&self) -> ToolKind {
        match self {
            Tool::Ball { .. } => ToolKind::Ball,
            Tool::Toric { .. } => ToolKind::Toric,
            Tool::Flat { .. } => ToolKind::Flat,
        }
    }

    /// Checks r > 0, R > 0, r ≤ R (the message names the offending argument).
    pub fn validated(self) -> Result<Tool> {
        let pos = |name: &str, v: f64| -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                return Err(OgaError::input(
                    format!("tool.{name}"),
                    format!("must be a finite length > 0 mm, got {v}"),
                ));
            }
            Ok(())
        };
        match self {
            Tool::Ball { r } => pos("r", r)?,
            Tool::Toric { big_r, r } => {
                pos("R", big_r)?;
                pos("r", r)?;
                if r > big_r {
                    return Err(OgaError::input(
                        "tool.r",
                        format!("corner radius r = {r} mm exceeds the tool radius R = {big_r} mm"),
                    ));
                }
            }
            Tool::Flat { big_r } => pos("R", big_r)?,
        }
        Ok(self)
    }

    /// Corner (ball) radius `r` of (1.1)/(1.2); 0 for the cylindrical tool.
    #[inline(always)]
    pub fn corner_radius(&self) -> f64 {
        match *self {
            Tool::Ball { r } => r,
            Tool::Toric { r, .. } => r,
            Tool::Flat { .. } => 0.0,
        }
    }

    /// Radial offset of the corner-circle centre from the axis (`R − r`); 0 for a ball.
    #[inline(always)]
    pub fn radial_offset(&self) -> f64 {
        match *self {
            Tool::Ball { .. } => 0.0,
            Tool::Toric { big_r, r } => big_r - r,
            Tool::Flat { big_r } => big_r,
        }
    }

    /// True when the contact point needs `v` of (1.3), i.e. the tool has a flat part.
    #[inline(always)]
    pub fn needs_v(&self) -> bool {
        self.radial_offset() > 0.0
    }

    /// `C_C − C_L` for tool axis `u` and surface normal `n`, from (1.1), (1.2),
    /// (1.4), i.e. (1.9): `C_C = C_L − r(n − u) − (R − r)·v`. `None` when `v` is
    /// undefined (u ∥ n with a tool that has a flat part).
    #[inline(always)]
    pub fn cc_offset(&self, u: V3, n: V3) -> Option<V3> {
        let r = self.corner_radius();
        let mut d = scale(sub(n, u), -r);
        let a = self.radial_offset();
        if a > 0.0 {
            let v = v_vector(u, n)?;
            d = axpy(d, -a, v);
        }
        Some(d)
    }

    /// `C_L − C_C` (the CAM direction, (1.1)–(1.4)).
    pub fn cl_from_cc(&self, cc: V3, u: V3, n: V3) -> Option<V3> {
        self.cc_offset(u, n).map(|d| sub(cc, d))
    }
}

/// `v = ((u ∧ n)/‖u ∧ n‖) ∧ u` of (1.3): the unit vector normal to `u`, in the
/// plane (u, n), on the side of `n`. Computed as the normalised `n − (n·u)u`
/// (the same vector, one cross product fewer).
#[inline(always)]
pub fn v_vector(u: V3, n: V3) -> Option<V3> {
    unit(axpy(n, -dot(n, u), u), 1e-12)
}

/// Tool positioning parameters θt (tilt) and θn (yaw), radians, with their
/// sines and cosines cached. Built by [`ToolPose::from_degrees`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolPose {
    pub tilt: f64,
    pub yaw: f64,
    /// Angle ψ, in the plane normal to `f`, from `n` to the projection of `u`
    /// (about `f`): `tan ψ = −sin θt sin θn / cos θt`. Zero when θn = 0.
    psi_c: f64,
    psi_s: f64,
}

impl ToolPose {
    /// θt in (−90°, 90°), θn any finite angle. For tools with a flat part θt ≠ 0
    /// (otherwise `v` of (1.3) is undefined).
    pub fn from_degrees(tilt_deg: f64, yaw_deg: f64, tool: &Tool) -> Result<ToolPose> {
        if !(tilt_deg.is_finite() && tilt_deg > -90.0 && tilt_deg < 90.0) {
            return Err(OgaError::input("tilt_deg", format!("tilt must be inside (-90, 90) degrees, got {tilt_deg}")));
        }
        if !yaw_deg.is_finite() {
            return Err(OgaError::input("yaw_deg", format!("yaw must be finite, got {yaw_deg}")));
        }
        if tool.needs_v() && tilt_deg.abs() < 1e-6 {
            return Err(OgaError::input(
                "tilt_deg",
                "a toric or cylindrical tool needs a non-zero tilt: with u = n the vector v of (1.3) and the contact point are undefined",
            ));
        }
        let (tilt, yaw) = (tilt_deg.to_radians(), yaw_deg.to_radians());
        let psi = (-(tilt.sin()) * yaw.sin()).atan2(tilt.cos());
        Ok(ToolPose { tilt, yaw, psi_c: psi.cos(), psi_s: psi.sin() })
    }

    /// Tool axis from (f, n) by the two rotations of Fig 1.5 (the CAM direction):
    /// `u = cos θt n + sin θt (cos θn f + sin θn (n ∧ f))`.
    pub fn tool_axis(&self, f: V3, n: V3) -> V3 {
        let m = axpy(scale(f, self.yaw.cos()), self.yaw.sin(), cross(n, f));
        axpy(scale(n, self.tilt.cos()), self.tilt.sin(), m)
    }

    /// Surface normal `n` solving (1.16) for the unit tool axis `u` and unit feed
    /// vector `f`: `n ⊥ f` exactly, and the projection of `u` on the plane normal
    /// to `f` makes the angle ψ with `n` that the tilt/yaw rotation prescribes.
    /// When (u, f) are consistent with (θt, θn) this satisfies all three lines of
    /// (1.16); when they are not (an actual path), it is the unique solution of
    /// the first line and of the ratio of the other two. With θn = 0 it is the
    /// closed form (1.17), `n = ((f ∧ u)/‖f ∧ u‖) ∧ f`, computed as the normalised
    /// `u − (u·f) f`. `None` when `u ∥ f`.
    #[inline(always)]
    pub fn normal(&self, u: V3, f: V3) -> Option<V3> {
        let p = unit(axpy(u, -dot(u, f), f), 1e-12)?;
        if self.psi_s == 0.0 {
            return Some(p);
        }
        // p = cos ψ n + sin ψ (f ∧ n)  ⇒  n = cos ψ p − sin ψ (f ∧ p).
        Some(axpy(scale(p, self.psi_c), -self.psi_s, cross(f, p)))
    }

    /// θn = 0: the normal is the closed form (1.17).
    #[inline(always)]
    pub fn yaw_free(&self) -> bool {
        self.psi_s == 0.0
    }

    /// Tilt recovered from (f, n, u) as in the validation of Fig 1.20: the angle
    /// between `n` and `u`, degrees.
    pub fn recovered_tilt_deg(n: V3, u: V3) -> f64 {
        dot(n, u).clamp(-1.0, 1.0).acos().to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tool_kinds_of_fig_1_3_by_name() {
        for s in ["ball", "toric", "flat"] {
            let kind: ToolKind = s.parse().unwrap();
            assert_eq!(kind.as_str(), s);
            assert_eq!(Tool::of_kind(kind, 6.0, 2.0).unwrap().kind(), kind);
        }
        assert_eq!("cylindrical".parse::<ToolKind>().unwrap(), ToolKind::Flat);
        assert_eq!(Tool::of_kind(ToolKind::Ball, 6.0, 2.0).unwrap(), Tool::Ball { r: 2.0 });
        let e = "drill".parse::<ToolKind>().unwrap_err().to_string();
        assert_eq!(e, "`tool`: unknown tool kind \"drill\" (expected ball, toric or flat)");
    }

    fn close(a: V3, b: V3, tol: f64) -> bool {
        norm(sub(a, b)) < tol
    }

    #[test]
    fn tool_validation_eq_1_1_to_1_4() {
        assert!(Tool::ball(0.0).is_err());
        assert!(Tool::ball(-1.0).is_err());
        assert!(Tool::toric(5.0, 6.0).is_err());
        assert!(Tool::toric(5.0, 0.0).is_err());
        assert!(Tool::flat(f64::NAN).is_err());
        assert!(Tool::toric(5.0, 5.0).is_ok());
        let e = Tool::toric(5.0, 6.0).unwrap_err().to_string();
        assert!(e.contains("tool.r"), "{e}");
    }

    #[test]
    fn normal_inverts_tool_axis_eq_1_16() {
        let tool = Tool::ball(5.0).unwrap();
        for &(tilt, yaw) in &[(5.0, 0.0), (5.0, 30.0), (-20.0, -45.0), (60.0, 170.0), (0.0, 10.0)] {
            let pose = ToolPose::from_degrees(tilt, yaw, &tool).unwrap();
            let f = unit([0.3, -0.5, 0.8], 0.0).unwrap();
            let n = unit(cross(f, [1.0, 0.2, 0.1]), 0.0).unwrap();
            let u = pose.tool_axis(f, n);
            assert!((norm(u) - 1.0).abs() < 1e-14);
            // (1.16) lines two and three
            assert!((dot(n, u) - pose.tilt.cos()).abs() < 1e-14);
            let m = axpy(scale(f, pose.yaw.cos()), pose.yaw.sin(), cross(n, f));
            assert!((dot(m, u) - pose.tilt.sin()).abs() < 1e-14);
            let n2 = pose.normal(u, f).unwrap();
            assert!(close(n, n2, 1e-13), "tilt {tilt} yaw {yaw}: {n:?} vs {n2:?}");
        }
    }

    #[test]
    fn closed_form_eq_1_17() {
        let tool = Tool::ball(5.0).unwrap();
        let pose = ToolPose::from_degrees(5.0, 0.0, &tool).unwrap();
        let f = unit([1.0, 2.0, -0.5], 0.0).unwrap();
        let u = unit([0.2, 0.1, 1.0], 0.0).unwrap();
        let fu = unit(cross(f, u), 0.0).unwrap();
        let n117 = cross(fu, f);
        assert!(close(pose.normal(u, f).unwrap(), n117, 1e-14));
    }

    #[test]
    fn cc_offsets_eq_1_1_1_2_1_4() {
        let n = [0.0, 0.0, 1.0];
        let t = 10f64.to_radians();
        let u = [t.sin(), 0.0, t.cos()];
        let cc = [1.0, 2.0, 3.0];
        // (1.1): C_L = C_C + r(n − u)
        let b = Tool::ball(5.0).unwrap();
        let cl = b.cl_from_cc(cc, u, n).unwrap();
        assert!(close(cl, add(cc, scale(sub(n, u), 5.0)), 1e-14));
        // toric with r = R is the ball
        let tr = Tool::toric(5.0, 5.0).unwrap();
        assert!(close(tr.cl_from_cc(cc, u, n).unwrap(), cl, 1e-14));
        // (1.4): C_L = C_C + R v, v ⊥ u in the (u, n) plane on the side of n
        let fl = Tool::flat(4.0).unwrap();
        let v = v_vector(u, n).unwrap();
        assert!(dot(v, u).abs() < 1e-15 && dot(v, n) > 0.0);
        assert!(close(fl.cl_from_cc(cc, u, n).unwrap(), add(cc, scale(v, 4.0)), 1e-14));
        // (1.3) literally
        let v13 = cross(unit(cross(u, n), 0.0).unwrap(), u);
        assert!(close(v, v13, 1e-14));
        // the contact point of a flat tool is its lowest point along n
        let rim_low = sub(fl.cl_from_cc(cc, u, n).unwrap(), scale(v, 4.0));
        assert!(close(rim_low, cc, 1e-14));
    }

    #[test]
    fn pose_validation() {
        let b = Tool::ball(5.0).unwrap();
        assert!(ToolPose::from_degrees(90.0, 0.0, &b).is_err());
        assert!(ToolPose::from_degrees(-90.0, 0.0, &b).is_err());
        assert!(ToolPose::from_degrees(f64::NAN, 0.0, &b).is_err());
        assert!(ToolPose::from_degrees(0.0, 0.0, &b).is_ok());
        assert!(ToolPose::from_degrees(0.0, 0.0, &Tool::flat(3.0).unwrap()).is_err());
        let e = ToolPose::from_degrees(95.0, 0.0, &b).unwrap_err().to_string();
        assert!(e.contains("tilt_deg"));
    }
}
