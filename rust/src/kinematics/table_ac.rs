//! The A/C tilting-rotary table (the Mikron UCP 710 of the thesis, LinuxCNC's
//! `xyzac-trt`).
//!
//! # Convention
//!
//! * The table tilts by A about machine X; the rotary table on it turns by C
//!   about the table normal. R_x(A) and R_z(C) are the usual *active*,
//!   right-handed rotations (A, C in degrees):
//!
//!   ```text
//!   R_x(A) = |1   0     0  |    R_z(C) = |cC  −sC  0|
//!            |0  cA   −sA  |             |sC   cC  0|
//!            |0  sA    cA  |             |0    0   1|
//!   ```
//! * A workpiece point p_w sits at machine position
//!   p_m = P + R_x(A)·R_z(C)·(W + p_w) (P, W: `kinematics.pivot`,
//!   `kinematics.workpiece_origin`).
//! * Tool axis in the workpiece frame (tip → spindle):
//!   u_w = (R_x(A)R_z(C))ᵀ·e_z = (sin A sin C, sin A cos C, cos A).
//! * Branches of a tool axis u = (i, j, k) off the pole: A ≥ 0 with
//!   C = atan2(i, j), and −A with C + 180°.
//! * Singular pose A = 0: C is free; A fitted by projection on the plane of
//!   e_z and the C direction (sin C, cos C, 0).
//!
//! LinuxCNC's `xyzac-trt` (trtfuncs.c, default `conventional-directions` =
//! false) maps machine to work coordinates with the same matrix
//! (R_x(A)R_z(C))ᵀ, so its A and C are these A and C.

/// R_x(A)·R_z(C), A and C in degrees.
#[inline]
pub fn rotation(a_deg: f64, c_deg: f64) -> [[f64; 3]; 3] {
    rotation_sin_cos(a_deg.to_radians().sin_cos(), c_deg.to_radians().sin_cos())
}

/// [`rotation`] from (sin, cos) of A and of C.
#[inline]
pub fn rotation_sin_cos((sa, ca): (f64, f64), (sc, cc): (f64, f64)) -> [[f64; 3]; 3] {
    [[cc, -sc, 0.0], [ca * sc, ca * cc, -sa], [sa * sc, sa * cc, ca]]
}

/// u = (sin A sin C, sin A cos C, cos A), A and C in degrees.
#[inline]
pub fn tool_axis(a_deg: f64, c_deg: f64) -> [f64; 3] {
    tool_axis_rad(a_deg.to_radians(), c_deg.to_radians())
}

/// As [`tool_axis`] with A and C in radians.
#[inline]
pub fn tool_axis_rad(a: f64, c: f64) -> [f64; 3] {
    let (sa, ca) = a.sin_cos();
    let (sc, cc) = c.sin_cos();
    [sa * sc, sa * cc, ca]
}

/// C (degrees) of the A ≥ 0 branch of a tool axis off the pole.
#[inline]
pub fn principal_c(i: f64, j: f64) -> f64 {
    i.atan2(j).to_degrees()
}

/// A (degrees) at the pole with C held at `c_deg`: the projection of u on
/// the plane of e_z and (sin C, cos C, 0).
#[inline]
pub fn pole_tilt(u: [f64; 3], c_deg: f64) -> f64 {
    let (sc, cc) = c_deg.to_radians().sin_cos();
    (u[0] * sc + u[1] * cc).atan2(u[2]).to_degrees()
}
