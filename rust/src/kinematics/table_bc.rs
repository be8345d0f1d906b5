//! The B/C trunnion table (Haas UMC, DMG DMU eVo, Hermle C-series; LinuxCNC's
//! `xyzbc-trt`).
//!
//! # Convention
//!
//! * The table tilts by B about machine Y; the rotary table on it turns by C
//!   about the table normal. R_y(B) and R_z(C) are the usual *active*,
//!   right-handed rotations (B, C in degrees):
//!
//!   ```text
//!   R_y(B) = | cB  0  sB|    R_z(C) = |cC  −sC  0|
//!            |  0  1   0|             |sC   cC  0|
//!            |−sB  0  cB|             |0    0   1|
//!
//!   R_y(B)·R_z(C) = | cB·cC  −cB·sC  sB|
//!                   |    sC      cC   0|
//!                   |−sB·cC   sB·sC  cB|
//!   ```
//! * A workpiece point p_w sits at machine position
//!   p_m = P + R_y(B)·R_z(C)·(W + p_w) (P: machine position of the B/C axes
//!   intersection with the gauge point at X = Y = Z = 0, `kinematics.pivot`;
//!   W: workpiece origin in the C-table frame, `kinematics.workpiece_origin`).
//! * Tool axis in the workpiece frame (tip → spindle):
//!   u_w = (R_y(B)R_z(C))ᵀ·e_z = (−sin B cos C, sin B sin C, cos B).
//!   So at C = 0 a positive B leans the tool towards workpiece −x: the table
//!   (and the part) turns about +Y, which brings the part's −x side up.
//! * Branches of a tool axis u = (i, j, k) off the pole: B ≥ 0 with
//!   C = atan2(j, −i), and −B with C + 180°.
//! * Singular pose B = 0: C is free; B fitted by projection on the plane of
//!   e_z and the C direction (−cos C, sin C, 0).
//!
//! # LinuxCNC's `xyzbc-trt`
//! trtfuncs.c writes its forward map (joints → work coordinates) with a
//! direction sign `con`: −1 by default (`conventional-directions` = false),
//! +1 otherwise. With x-offset = z-offset = 0 (B and C axes intersecting, the
//! single pivot modelled here) the forward rotation is, for con = −1,
//! |cC·cB  sC  −cC·sB; −sC·cB  cC  sC·sB; sB  0  cB| = (R_y(B)R_z(C))ᵀ: its B
//! and C are these B and C. With con = +1 its B and C are −B and −C here.
//! LinuxCNC's x-/z-offset (the C axis off the B axis) has no counterpart: the
//! axes here intersect at the pivot.

/// R_y(B)·R_z(C), B and C in degrees.
#[inline]
pub fn rotation(b_deg: f64, c_deg: f64) -> [[f64; 3]; 3] {
    rotation_sin_cos(b_deg.to_radians().sin_cos(), c_deg.to_radians().sin_cos())
}

/// [`rotation`] from (sin, cos) of B and of C.
#[inline]
pub fn rotation_sin_cos((sb, cb): (f64, f64), (sc, cc): (f64, f64)) -> [[f64; 3]; 3] {
    [[cb * cc, -cb * sc, sb], [sc, cc, 0.0], [-sb * cc, sb * sc, cb]]
}

/// u = (−sin B cos C, sin B sin C, cos B), B and C in degrees.
#[inline]
pub fn tool_axis(b_deg: f64, c_deg: f64) -> [f64; 3] {
    tool_axis_rad(b_deg.to_radians(), c_deg.to_radians())
}

/// As [`tool_axis`] with B and C in radians.
#[inline]
pub fn tool_axis_rad(b: f64, c: f64) -> [f64; 3] {
    let (sb, cb) = b.sin_cos();
    let (sc, cc) = c.sin_cos();
    [-sb * cc, sb * sc, cb]
}

/// C (degrees) of the B ≥ 0 branch of a tool axis off the pole.
#[inline]
pub fn principal_c(i: f64, j: f64) -> f64 {
    j.atan2(-i).to_degrees()
}

/// B (degrees) at the pole with C held at `c_deg`: the projection of u on
/// the plane of e_z and (−cos C, sin C, 0).
#[inline]
pub fn pole_tilt(u: [f64; 3], c_deg: f64) -> f64 {
    let (sc, cc) = c_deg.to_radians().sin_cos();
    (-u[0] * cc + u[1] * sc).atan2(u[2]).to_degrees()
}

#[cfg(test)]
mod tests {
    use crate::errors::OgaError;
    use crate::kinematics::{fkt_one, ikt, linear_axes, rotary_candidates, KinematicsKind};
    use crate::machine::{Kinematics, Machine};

    fn m() -> Machine {
        Machine::generic_bc_trunnion()
    }

    /// Tiny deterministic generator (no dev-dependency needed).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }
    fn norm(a: [f64; 3]) -> f64 {
        (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
    }
    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    }
    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        norm(sub(a, b)) < tol
    }

    #[test]
    fn round_trip_random_poses() {
        // FKT∘IKT = identity on 20 000 random C_L and tool axes (B inside
        // b_range, any C), chained as a program: the branch nearest to the
        // previous pose, C unwrapped.
        let m = m();
        let k = &m.kinematics;
        let mut g = Lcg(11);
        let mut prev = None;
        for _ in 0..20000 {
            let b = g.range(k.a_range[0], k.a_range[1]);
            let c = g.range(-180.0, 180.0);
            let u = super::tool_axis(b, c);
            let row = [g.range(-300.0, 300.0), g.range(-300.0, 300.0), g.range(-200.0, 200.0), u[0], u[1], u[2]];
            let q = ikt(&m, &[row], prev).unwrap()[0];
            let back = fkt_one(k, &q);
            for n in 0..3 {
                assert!((back[n] - row[n]).abs() < 1e-9, "{row:?} {back:?}");
                assert!((back[3 + n] - row[3 + n]).abs() < 1e-12, "{row:?} {back:?}");
            }
            assert!(q[3] >= k.a_range[0] - 1e-9 && q[3] <= k.a_range[1] + 1e-9, "{q:?}");
            if let Some(p) = prev {
                assert!((q[4] - p[4]).abs() <= 180.0 + 1e-9, "C not unwrapped: {p:?} -> {q:?}");
            }
            prev = Some(q);
        }
    }

    #[test]
    fn the_table_moves_the_workpiece_rigidly() {
        // At any joint pose the workpiece → machine map is a proper rigid
        // motion: distances and handedness of workpiece points are kept.
        let m = m();
        let k = &m.kinematics;
        let mut g = Lcg(5);
        for _ in 0..2000 {
            let (b, c) = (g.range(-110.0, 110.0), g.range(-720.0, 720.0));
            let p: Vec<[f64; 3]> =
                (0..3).map(|_| [g.range(-200.0, 200.0), g.range(-200.0, 200.0), g.range(-100.0, 100.0)]).collect();
            let q: Vec<[f64; 3]> = p.iter().map(|x| linear_axes(k, *x, b, c)).collect();
            for (i, j) in [(0, 1), (1, 2), (0, 2)] {
                let (dp, dq) = (norm(sub(p[i], p[j])), norm(sub(q[i], q[j])));
                assert!((dp - dq).abs() < 1e-9, "distance {dp} became {dq} at B = {b}, C = {c}");
            }
            // The normal of the workpiece triangle turns with the table:
            // R·(n_w) = n_m, and the tool axis (R ᵀ e_z) is a unit vector.
            let n_w = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            let n_m = cross(sub(q[1], q[0]), sub(q[2], q[0]));
            let r = KinematicsKind::TableBc.rotation(b, c);
            let rn = [
                r[0][0] * n_w[0] + r[0][1] * n_w[1] + r[0][2] * n_w[2],
                r[1][0] * n_w[0] + r[1][1] * n_w[1] + r[1][2] * n_w[2],
                r[2][0] * n_w[0] + r[2][1] * n_w[1] + r[2][2] * n_w[2],
            ];
            assert!(close(rn, n_m, 1e-6 * norm(n_w)), "handedness lost at B = {b}, C = {c}");
            assert!((norm(super::tool_axis(b, c)) - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn hand_computed_poses() {
        let m = m();
        let k = &m.kinematics;
        let g0 = |b, c| linear_axes(k, [0.0, 0.0, 0.0], b, c);
        let dir = |p: [f64; 3], b, c| sub(linear_axes(k, p, b, c), g0(b, c));
        // B = C = 0: the workpiece axes are the machine axes; the workpiece
        // origin is at P + W with the gauge point L above it.
        let o = g0(0.0, 0.0);
        assert!(close(o, [0.0, 0.0, -250.0 + 50.0 + 100.0], 1e-12), "{o:?}");
        // B = 90° (R_y: x → −z, z → +x): the workpiece +x edge points down,
        // its +z (the table normal) along machine +X, +y unchanged; the tool
        // axis in the workpiece is −x.
        assert!(close(dir([1.0, 0.0, 0.0], 90.0, 0.0), [0.0, 0.0, -1.0], 1e-12));
        assert!(close(dir([0.0, 0.0, 1.0], 90.0, 0.0), [1.0, 0.0, 0.0], 1e-12));
        assert!(close(dir([0.0, 1.0, 0.0], 90.0, 0.0), [0.0, 1.0, 0.0], 1e-12));
        assert!(close(super::tool_axis(90.0, 0.0), [-1.0, 0.0, 0.0], 1e-15));
        // C = 90° at B = 0: the table turns +x onto machine +Y.
        assert!(close(dir([1.0, 0.0, 0.0], 0.0, 90.0), [0.0, 1.0, 0.0], 1e-12));
        // B = 30°, C = 90°: the tool leans towards workpiece +y by 30°.
        let u = super::tool_axis(30.0, 90.0);
        assert!(close(u, [0.0, 0.5, 3f64.sqrt() / 2.0], 1e-15), "{u:?}");
        // The tool tip on the workpiece point (10, 0, 0) at B = 90°: the point
        // sits 10 mm below the table centre, the gauge point L along +X from it.
        let q = ikt(&m, &[[10.0, 0.0, 0.0, -1.0, 0.0, 0.0]], None).unwrap()[0];
        assert!((q[3] - 90.0).abs() < 1e-12 && q[4].abs() < 1e-12, "{q:?}");
        // origin at 90°: P + R_y(90)·W = (50, 0, −250); the point 10 mm below
        // it; the gauge point 100 mm above the tip (machine +Z).
        assert!(close([q[0], q[1], q[2]], [50.0, 0.0, -250.0 - 10.0 + 100.0], 1e-12), "{q:?}");
    }

    #[test]
    fn branches_pole_and_ranges() {
        let m = m();
        // u = (−sin 20°, 0, cos 20°): B = +20 with C = 0, or B = −20 with C = 180.
        let s = 20f64.to_radians();
        let row = [0.0, 0.0, 0.0, -s.sin(), 0.0, s.cos()];
        let q = ikt(&m, &[row], None).unwrap()[0];
        assert!((q[3] - 20.0).abs() < 1e-12 && q[4].abs() < 1e-12, "{q:?}");
        let q = ikt(&m, &[row], Some([0.0, 0.0, 0.0, -15.0, 170.0])).unwrap()[0];
        assert!((q[3] + 20.0).abs() < 1e-12 && (q[4] - 180.0).abs() < 1e-12, "{q:?}");
        let cands = rotary_candidates(&m.kinematics, [row[3], row[4], row[5]]);
        assert_eq!(cands.len(), 2);
        // The pole keeps C and fits B.
        let q = ikt(&m, &[[1.0, 2.0, 3.0, 0.0, 0.0, 1.0]], Some([0.0, 0.0, 0.0, 5.0, 42.0])).unwrap()[0];
        assert_eq!((q[3], q[4]), (0.0, 42.0));
        // B = 120° is outside [−110, 110] on both branches: refused, naming
        // the sample and the B range.
        let t = 120f64.to_radians();
        let rows = [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, -t.sin(), 0.0, t.cos()]];
        match ikt(&m, &rows, None) {
            Err(OgaError::Unreachable { sample, message }) => {
                assert_eq!(sample, 1);
                assert!(message.contains("|B| = 120") && message.contains("B range [-110, 110]"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        let e = crate::kinematics::fkt(&m, &[[0.0, 0.0, 0.0, f64::NAN, 0.0]]).unwrap_err().to_string();
        assert!(e.contains("joint B") && e.contains("sample 0"), "{e}");
    }

    /// LinuxCNC's xyzbc-trt forward map as trtfuncs.c states it, with its
    /// x-offset = 0 and z-offset = 0 (B and C axes intersect, as modelled
    /// here), so that dz = tool length: joints (X, Y, Z, B, C) → the work
    /// position LinuxCNC reports (the tool tip plus dz·e_z, which its tool
    /// offset takes off again). `con`: −1 for the default
    /// conventional-directions = false, +1 for true.
    fn linuxcnc_xyzbc_forward(rot_point: [f64; 3], dt: f64, con: f64, j: [f64; 5]) -> [f64; 3] {
        let (sb, cb) = j[3].to_radians().sin_cos();
        let (sc, cc) = j[4].to_radians().sin_cos();
        let (x, y, z) = (j[0] - rot_point[0], j[1] - rot_point[1], j[2] - dt - rot_point[2]);
        [
            cc * cb * x - con * sc * y + con * cc * sb * z + rot_point[0],
            con * sc * cb * x + cc * y + sc * sb * z + rot_point[1],
            -con * sb * x + cb * z + dt + rot_point[2],
        ]
    }

    /// Its inverse as trtfuncs.c states it (same offsets): work position and
    /// B, C → joints X, Y, Z.
    fn linuxcnc_xyzbc_inverse(rot_point: [f64; 3], dt: f64, con: f64, w: [f64; 3], b: f64, c: f64) -> [f64; 3] {
        let (sb, cb) = b.to_radians().sin_cos();
        let (sc, cc) = c.to_radians().sin_cos();
        let (x, y, z) = (w[0] - rot_point[0], w[1] - rot_point[1], w[2] - rot_point[2]);
        let (dpx, dpz) = (con * sb * dt, -cb * dt + dt);
        [
            cc * cb * x + con * sc * cb * y - con * sb * z + dpx + rot_point[0],
            -con * sc * x + cc * y + rot_point[1],
            con * cc * sb * x + sc * sb * y + cb * z + dpz + rot_point[2],
        ]
    }

    #[test]
    fn linuxcnc_xyzbc_trt_cross_check() {
        // Our (B, C) are LinuxCNC's with conventional-directions = false
        // (con = −1): both forward maps rotate by (R_y(B)R_z(C))ᵀ. With
        // conventional-directions = true (con = +1) LinuxCNC's (B, C) are our
        // (−B, −C). The origins: LinuxCNC's work frame has its origin where
        // the machine's is at B = C = 0 and rotates about its rot point, so
        // its rot point is our pivot P and our workpiece origin W = −P. Its
        // work position is the tool tip plus dz·e_z (its tool offset is taken
        // off outside the kinematics): compared here with our C_L + L·e_z.
        let rp = [12.5, -40.0, -250.0];
        let l = 100.0;
        let kin = Kinematics {
            kind: KinematicsKind::TableBc,
            tool_length: l,
            pivot: rp,
            workpiece_origin: rp.map(|v| -v),
            ..m().kinematics
        };
        let mut g = Lcg(3);
        for _ in 0..500 {
            let j = [
                g.range(-300.0, 300.0),
                g.range(-200.0, 200.0),
                g.range(-400.0, 0.0),
                g.range(-110.0, 110.0),
                g.range(-360.0, 360.0),
            ];
            let ours = fkt_one(&kin, &j);
            let tip_plus_l = [ours[0], ours[1], ours[2] + l];
            let lc = linuxcnc_xyzbc_forward(rp, l, -1.0, j);
            assert!(close(tip_plus_l, lc, 1e-9), "{j:?}: ours {tip_plus_l:?}, LinuxCNC {lc:?}");
            let lc_conv = linuxcnc_xyzbc_forward(rp, l, 1.0, [j[0], j[1], j[2], -j[3], -j[4]]);
            assert!(close(tip_plus_l, lc_conv, 1e-9), "{j:?}: conventional directions");
            // The inverse: joints from the work position and B, C.
            let back = linuxcnc_xyzbc_inverse(rp, l, -1.0, lc, j[3], j[4]);
            let ours_back = linear_axes(&kin, [ours[0], ours[1], ours[2]], j[3], j[4]);
            assert!(close(back, [j[0], j[1], j[2]], 1e-9) && close(ours_back, back, 1e-9), "{j:?}");
            // LinuxCNC's work frame's z axis seen from the tool (its third
            // column of the forward rotation, con = −1) is our tool axis u.
            let (sb, cb) = j[3].to_radians().sin_cos();
            let (sc, cc) = j[4].to_radians().sin_cos();
            assert!(close([ours[3], ours[4], ours[5]], [-cc * sb, sc * sb, cb], 1e-15));
        }
        // One value by hand: X = 100 at B = 90°, C = 0 with the rot point at
        // the origin and no tool: the work x of the joint point is 0 and its
        // work z is +100 (LinuxCNC: z = −con·sin B·X = 100 for con = −1).
        let lc = linuxcnc_xyzbc_forward([0.0; 3], 0.0, -1.0, [100.0, 0.0, 0.0, 90.0, 0.0]);
        assert!(close(lc, [0.0, 0.0, 100.0], 1e-12), "{lc:?}");
        let kin0 = Kinematics { tool_length: 0.0, pivot: [0.0; 3], workpiece_origin: [0.0; 3], ..kin };
        let ours = fkt_one(&kin0, &[100.0, 0.0, 0.0, 90.0, 0.0]);
        assert!(close([ours[0], ours[1], ours[2]], [0.0, 0.0, 100.0], 1e-12), "{ours:?}");
    }
}
