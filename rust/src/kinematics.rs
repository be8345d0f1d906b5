//! FKT / IKT of a 5-axis machine with a tilting-rotary table: the kinds
//! of [`KinematicsKind`], one convention per file (`table_ac.rs`: A/C, the
//! Mikron UCP 710; `table_bc.rs`: B/C trunnion). This file holds what the
//! kinds share.
//!
//! # Frames (ARCHITECTURE.md, thesis §1.2 and Fig 2.1's machine)
//!
//! * machine frame: X, Y, Z position the spindle *gauge point* G = (X, Y, Z);
//!   the tool is fixed along machine +Z, its tip is C_L,m = G − tool_length·e_z.
//! * the table tilts by the *tilt* axis T (A about machine X, or B about
//!   machine Y), the rotary table turns by C about the table normal; R(T, C)
//!   is the kind's rotation (`rotation` in its file).
//! * a point p_w of the workpiece frame sits at machine position
//!   p_m = P + R(T, C)·(W + p_w), with the machine-file offsets
//!   P = `kinematics.pivot` (machine position of the T/C axes intersection when
//!   the gauge point is at X = Y = Z = 0) and W = `kinematics.workpiece_origin`
//!   (the workpiece origin in the C-table frame, relative to the pivot).
//! * tool axis seen in the workpiece frame (pointing from the tip to the
//!   spindle): u_w = R(T, C)ᵀ·e_z, the third row of R.
//!
//! FKT: C_L,w = R(T, C)ᵀ·(G − L·e_z − P) − W, u_w as above.
//! IKT: T, C from u_w (two branches: T ≥ 0 with the kind's principal C, T ≤ 0
//! with C + 180°); G = P + R(T, C)·(W + C_L,w) + L·e_z.
//!
//! Joint rows are [X, Y, Z, T, C]; `kinematics.a_range` is the range of T
//! (read from the file's `a_range` or `b_range`, by kind).
//!
//! # IKT rules
//! * the branch inside `a_range` (and `c_range` when the table is not endless)
//!   closest (Euclidean in degrees over T, C) to the previous pose is taken;
//! * C is unwrapped: the multiple of 360° nearest to the previous C;
//! * at the singular pose T = 0 (|sin T| < [`SINGULAR_SIN_A`]) C keeps its
//!   previous value and T is fitted by projection, so u is reproduced within
//!   `SINGULAR_SIN_A`;
//! * u is normalised; |‖u‖ − 1| > [`UNIT_TOLERANCE`] or non-finite input is an
//!   error naming the sample; a pose with no branch inside the ranges is
//!   `OgaError::Unreachable` naming the sample.
//!
//! Units: mm and degrees at this API.

mod table_ac;
mod table_bc;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::errors::{OgaError, Result};
use crate::machine::AxisId;
use crate::machine::{Kinematics, Machine};

/// Accepted deviation of ‖u‖ from 1 before normalisation. CAM files print u
/// with 5 to 7 decimals (‖u‖ off by up to ~2e-5); a larger deviation means u is
/// not a unit vector at all (a direction or a typo), which is refused.
pub const UNIT_TOLERANCE: f64 = 1e-4;

/// Below this |sin T| (T: the tilt, A or B) the tool axis is taken as the table normal (T = 0
/// singularity) and C keeps its previous value. Small enough that the tool
/// axis round trip stays within 1e-12.
pub const SINGULAR_SIN_A: f64 = 1e-12;

/// Slack on the tilt (A or B) and C ranges, degrees (absorbs the rounding of a pose exactly
/// on a limit).
pub const RANGE_SLACK_DEG: f64 = 1e-9;

/// Which admissible range a joint pose leaves ([`Kinematics::outside_ranges`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutsideRanges {
    /// The tilt T (A or B) is outside `a_range`.
    pub tilt: bool,
    /// C is outside `c_range` (never on an endless table).
    pub c: bool,
}

/// The range rule of the IKT, for every caller that checks given joints
/// (a joint program, the planner's block joints, a joint spline between
/// blocks): each range widened by [`RANGE_SLACK_DEG`], NaN outside it; an
/// endless table has no C range to leave.
impl Kinematics {
    pub fn in_tilt_range(&self, t_deg: f64) -> bool {
        t_deg >= self.a_range[0] - RANGE_SLACK_DEG && t_deg <= self.a_range[1] + RANGE_SLACK_DEG
    }

    pub fn in_c_range(&self, c_deg: f64) -> bool {
        self.c_range.map_or(true, |[lo, hi]| c_deg >= lo - RANGE_SLACK_DEG && c_deg <= hi + RANGE_SLACK_DEG)
    }

    /// None when (T, C) in degrees lies inside both ranges, else which it leaves.
    pub fn outside_ranges(&self, t_deg: f64, c_deg: f64) -> Option<OutsideRanges> {
        let out = OutsideRanges { tilt: !self.in_tilt_range(t_deg), c: !self.in_c_range(c_deg) };
        (out.tilt || out.c).then_some(out)
    }

    /// "the A range [lo, hi]°", followed on a table that is not endless by
    /// " `joiner` the C range [lo, hi]°" (`joiner`: "or", "and").
    pub fn ranges_text(&self, joiner: &str) -> String {
        format!(
            "the {} range [{}, {}]°{}",
            self.kind.tilt_name(),
            self.a_range[0],
            self.a_range[1],
            self.c_range.map(|c| format!(" {joiner} the C range [{}, {}]°", c[0], c[1])).unwrap_or_default()
        )
    }
}

/// The kinematic structure of the machine (`[kinematics] kind`): which axis
/// tilts the table. Each kind's convention is written at the top of its file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KinematicsKind {
    /// Table tilting by A about machine X, rotary table C (`table_ac.rs`).
    #[default]
    TableAc,
    /// Trunnion tilting by B about machine Y, rotary table C (`table_bc.rs`).
    TableBc,
}

impl KinematicsKind {
    pub const ALL: [KinematicsKind; 2] = [KinematicsKind::TableAc, KinematicsKind::TableBc];

    pub fn as_str(self) -> &'static str {
        match self {
            KinematicsKind::TableAc => "table_ac",
            KinematicsKind::TableBc => "table_bc",
        }
    }

    /// The tilting axis: A or B.
    pub fn tilt_axis(self) -> AxisId {
        match self {
            KinematicsKind::TableAc => AxisId::A,
            KinematicsKind::TableBc => AxisId::B,
        }
    }

    /// Name of the tilting axis, "A" or "B".
    pub fn tilt_name(self) -> &'static str {
        self.tilt_axis().name()
    }

    /// The five joints in the order of every (N, 5) array: X, Y, Z, tilt, C.
    pub fn axis_ids(self) -> [AxisId; 5] {
        [AxisId::X, AxisId::Y, AxisId::Z, self.tilt_axis(), AxisId::C]
    }

    /// Their names ("X", "Y", "Z", "A" or "B", "C").
    pub fn axis_names(self) -> [&'static str; 5] {
        self.axis_ids().map(AxisId::name)
    }

    /// R(T, C) of the kind's convention, degrees.
    #[inline]
    pub fn rotation(self, t_deg: f64, c_deg: f64) -> [[f64; 3]; 3] {
        match self {
            KinematicsKind::TableAc => table_ac::rotation(t_deg, c_deg),
            KinematicsKind::TableBc => table_bc::rotation(t_deg, c_deg),
        }
    }

    /// [`KinematicsKind::rotation`] from (sin, cos) of T and of C
    /// ([`joint_sin_cos`] of the degrees gives the same bits).
    #[inline]
    pub fn rotation_sin_cos(self, t: (f64, f64), c: (f64, f64)) -> [[f64; 3]; 3] {
        match self {
            KinematicsKind::TableAc => table_ac::rotation_sin_cos(t, c),
            KinematicsKind::TableBc => table_bc::rotation_sin_cos(t, c),
        }
    }

    /// The workpiece tool axis of rotary joints (T, C) in degrees.
    #[inline]
    pub fn tool_axis(self, t_deg: f64, c_deg: f64) -> [f64; 3] {
        self.tool_axis_fn()(t_deg, c_deg)
    }

    /// [`Self::tool_axis`] as a plain function (for the path searches).
    pub fn tool_axis_fn(self) -> fn(f64, f64) -> [f64; 3] {
        match self {
            KinematicsKind::TableAc => table_ac::tool_axis,
            KinematicsKind::TableBc => table_bc::tool_axis,
        }
    }

    /// The workpiece tool axis of rotary joints (T, C) in radians.
    #[inline]
    pub fn tool_axis_rad(self, t: f64, c: f64) -> [f64; 3] {
        match self {
            KinematicsKind::TableAc => table_ac::tool_axis_rad(t, c),
            KinematicsKind::TableBc => table_bc::tool_axis_rad(t, c),
        }
    }

    /// C (degrees, principal value) of the T ≥ 0 branch of a tool axis off
    /// the pole, from its components i, j.
    #[inline]
    pub fn principal_c(self, i: f64, j: f64) -> f64 {
        match self {
            KinematicsKind::TableAc => table_ac::principal_c(i, j),
            KinematicsKind::TableBc => table_bc::principal_c(i, j),
        }
    }

    /// T (degrees) of a tool axis at the pole with C held at `c_deg`.
    #[inline]
    fn pole_tilt(self, u: [f64; 3], c_deg: f64) -> f64 {
        match self {
            KinematicsKind::TableAc => table_ac::pole_tilt(u, c_deg),
            KinematicsKind::TableBc => table_bc::pole_tilt(u, c_deg),
        }
    }
}

impl fmt::Display for KinematicsKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for KinematicsKind {
    type Err = OgaError;

    fn from_str(s: &str) -> Result<Self> {
        KinematicsKind::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| {
            OgaError::field("kinematics.kind", format!("unknown kind {s:?} (expected \"table_ac\" or \"table_bc\")"))
        })
    }
}

#[inline]
fn rot(kin: &Kinematics, t_deg: f64, c_deg: f64) -> [[f64; 3]; 3] {
    kin.kind.rotation(t_deg, c_deg)
}

#[inline]
fn mul(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}

#[inline]
fn mul_t(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

/// (sin, cos) of a rotary joint in degrees, as the rotations take it.
#[inline]
pub fn joint_sin_cos(deg: f64) -> (f64, f64) {
    deg.to_radians().sin_cos()
}

/// Forward kinematics of one pose q = [X, Y, Z, T, C] (mm, deg; T = A or B) →
/// [x, y, z, i, j, k] (workpiece C_L in mm, unit tool axis).
pub fn fkt_one(kin: &Kinematics, q: &[f64; 5]) -> [f64; 6] {
    fkt_sin_cos(kin, q, [joint_sin_cos(q[3]), joint_sin_cos(q[4])])
}

/// [`fkt_one`] with the rotary joints given as their (sin, cos) `sc` = [T, C]
/// (q[3], q[4] are not read): a search that evaluates many combinations of
/// the same candidate trajectories takes the sines once per candidate.
#[inline]
pub fn fkt_sin_cos(kin: &Kinematics, q: &[f64; 5], sc: [(f64, f64); 2]) -> [f64; 6] {
    let r = kin.kind.rotation_sin_cos(sc[0], sc[1]);
    let rel = [q[0] - kin.pivot[0], q[1] - kin.pivot[1], q[2] - kin.tool_length - kin.pivot[2]];
    let w = mul_t(&r, rel);
    // u_w = Rᵀ e_z = third row of R.
    [
        w[0] - kin.workpiece_origin[0],
        w[1] - kin.workpiece_origin[1],
        w[2] - kin.workpiece_origin[2],
        r[2][0],
        r[2][1],
        r[2][2],
    ]
}

/// Joint position [X, Y, Z] for a workpiece C_L at given tilt T and C (deg).
pub fn linear_axes(kin: &Kinematics, cl: [f64; 3], a_deg: f64, c_deg: f64) -> [f64; 3] {
    let r = rot(kin, a_deg, c_deg);
    let p =
        mul(&r, [cl[0] + kin.workpiece_origin[0], cl[1] + kin.workpiece_origin[1], cl[2] + kin.workpiece_origin[2]]);
    [p[0] + kin.pivot[0], p[1] + kin.pivot[1], p[2] + kin.pivot[2] + kin.tool_length]
}

/// Nearest value to `prev` among c + 360·n.
#[inline]
fn unwrap_near(c: f64, prev: f64) -> f64 {
    c + 360.0 * ((prev - c) / 360.0).round()
}

/// Validates and normalises a tool axis; `name`/`sample` locate errors.
pub fn unit_axis(u: [f64; 3], name: &str, sample: usize) -> Result<[f64; 3]> {
    if !(u[0].is_finite() && u[1].is_finite() && u[2].is_finite()) {
        return Err(OgaError::input_at(
            name,
            sample,
            format!("tool axis u = ({}, {}, {}) is not finite", u[0], u[1], u[2]),
        ));
    }
    let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    if (n - 1.0).abs() > UNIT_TOLERANCE {
        return Err(OgaError::input_at(
            name,
            sample,
            format!("tool axis u = ({}, {}, {}) has norm {n}, not 1 within {UNIT_TOLERANCE}", u[0], u[1], u[2]),
        ));
    }
    Ok([u[0] / n, u[1] / n, u[2] / n])
}

/// Rotary joints (T, C) in degrees (T = A or B) for a unit tool axis `u`,
/// given the previous (T, C). Returns `None` when no branch lies inside the ranges.
pub fn rotary_axes(kin: &Kinematics, u: [f64; 3], prev_a: f64, prev_c: f64) -> Option<(f64, f64)> {
    let [i, j, k] = u;
    let r = (i * i + j * j).sqrt();
    let in_a = |a: f64| kin.in_tilt_range(a);
    // C inside c_range, the multiple of 360° nearest to prev_c that fits.
    let fit_c = |c: f64| -> Option<f64> {
        let c0 = unwrap_near(c, prev_c);
        match kin.c_range {
            None => Some(c0),
            Some(_) => [c0, c0 - 360.0, c0 + 360.0, c0 - 720.0, c0 + 720.0]
                .into_iter()
                .filter(|&x| kin.in_c_range(x))
                .min_by(|x, y| (x - prev_c).abs().total_cmp(&(y - prev_c).abs())),
        }
    };
    if r < SINGULAR_SIN_A {
        // T = 0 singularity: C is free; keep it, fit T by projection on the
        // plane spanned by e_z and the C direction.
        let a = kin.kind.pole_tilt(u, prev_c);
        if in_a(a) {
            return Some((a, prev_c));
        }
        return None;
    }
    let c1 = kin.kind.principal_c(i, j);
    let a1 = r.atan2(k).to_degrees(); // in (0, 180]
    let mut best: Option<(f64, f64, f64)> = None;
    for (a, c) in [(a1, c1), (-a1, c1 + 180.0)] {
        if !in_a(a) {
            continue;
        }
        if let Some(c) = fit_c(c) {
            let d = (a - prev_a).powi(2) + (c - prev_c).powi(2);
            if best.map_or(true, |b| d < b.2) {
                best = Some((a, c, d));
            }
        }
    }
    best.map(|(a, c, _)| (a, c))
}

/// One IKT solution of a tool axis on the rotary joints, before a winding is
/// chosen: the tilt T (A or B, field `a`) in degrees and C as its principal
/// value (any C + 360°·n is the same pose). `free_c`: the axis is on the
/// T = 0 singularity, where every C gives the same tool axis (`c` is then
/// meaningless; the path keeps the C it arrives with).
///
/// The planner chooses among the candidates of all blocks at once
/// (`crate::rotary_path`), whatever the kinematics kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotaryCandidate {
    pub a: f64,
    pub c: f64,
    pub free_c: bool,
}

/// The IKT solutions of a unit tool axis whose tilt T lies inside `a_range`:
/// at most two (T ≥ 0 with the kind's principal C, e.g. atan2(i, j) on A/C,
/// atan2(j, −i) on B/C, and T ≤ 0 with C + 180°), one on the T = 0
/// singularity. Empty when the axis is out of reach. The C range (a table
/// that is not endless) restricts the windings, not the candidates.
pub fn rotary_candidates(kin: &Kinematics, u: [f64; 3]) -> Vec<RotaryCandidate> {
    let [i, j, k] = u;
    let r = (i * i + j * j).sqrt();
    let in_a = |a: f64| kin.in_tilt_range(a);
    if r < SINGULAR_SIN_A {
        let a = r.atan2(k).to_degrees();
        return if in_a(a) { vec![RotaryCandidate { a, c: 0.0, free_c: true }] } else { Vec::new() };
    }
    let c1 = kin.kind.principal_c(i, j);
    let a1 = r.atan2(k).to_degrees(); // in (0, 180]
    let c2 = if c1 > 0.0 { c1 - 180.0 } else { c1 + 180.0 };
    [(a1, c1), (-a1, c2)]
        .into_iter()
        .filter(|&(a, _)| in_a(a))
        .map(|(a, c)| RotaryCandidate { a, c, free_c: false })
        .collect()
}

/// The tool axis of rotary joints (T, C) in degrees (the kind's convention).
#[inline]
pub fn axis_of_rotary(kin: &Kinematics, t_deg: f64, c_deg: f64) -> [f64; 3] {
    kin.kind.tool_axis(t_deg, c_deg)
}

/// Inverse kinematics of one pose with the previous (T, C).
pub fn ikt_one(kin: &Kinematics, cl_u: &[f64; 6], prev_a: f64, prev_c: f64, sample: usize) -> Result<[f64; 5]> {
    for (n, v) in cl_u[..3].iter().enumerate() {
        if !v.is_finite() {
            return Err(OgaError::input_at("cl_u", sample, format!("C_L coordinate {} is {v}", ["x", "y", "z"][n])));
        }
    }
    let u = unit_axis([cl_u[3], cl_u[4], cl_u[5]], "cl_u", sample)?;
    let t = kin.kind.tilt_name();
    let (a, c) = rotary_axes(kin, u, prev_a, prev_c).ok_or_else(|| OgaError::Unreachable {
        sample,
        message: format!(
            "tool axis u = ({:.9}, {:.9}, {:.9}) needs |{t}| = {:.6}°, outside {}",
            u[0],
            u[1],
            u[2],
            u[2].clamp(-1.0, 1.0).acos().to_degrees(),
            kin.ranges_text("or")
        ),
    })?;
    let p = linear_axes(kin, [cl_u[0], cl_u[1], cl_u[2]], a, c);
    Ok([p[0], p[1], p[2], a, c])
}

/// Vectorised IKT: rows [x, y, z, i, j, k] (mm, unit vector) → rows
/// [X, Y, Z, T, C] (mm, deg; T = A or B). `previous` is the pose before the
/// first row (default T = C = 0); branch choice and C unwrapping follow the rows in order.
pub fn ikt(machine: &Machine, cl_u: &[[f64; 6]], previous: Option<[f64; 5]>) -> Result<Vec<[f64; 5]>> {
    let kin = &machine.kinematics;
    let (mut pa, mut pc) = match previous {
        Some(p) => {
            if !(p[3].is_finite() && p[4].is_finite()) {
                return Err(OgaError::input(
                    "previous",
                    format!("{} and C of the previous pose must be finite", kin.kind.tilt_name()),
                ));
            }
            (p[3], p[4])
        }
        None => (0.0, 0.0),
    };
    let mut out = Vec::with_capacity(cl_u.len());
    for (k, row) in cl_u.iter().enumerate() {
        let q = ikt_one(kin, row, pa, pc, k)?;
        pa = q[3];
        pc = q[4];
        out.push(q);
    }
    Ok(out)
}

/// Vectorised FKT: rows [X, Y, Z, T, C] → rows [x, y, z, i, j, k].
pub fn fkt(machine: &Machine, q: &[[f64; 5]]) -> Result<Vec<[f64; 6]>> {
    let kin = &machine.kinematics;
    q.iter()
        .enumerate()
        .map(|(k, row)| {
            if let Some(n) = row.iter().position(|v| !v.is_finite()) {
                return Err(OgaError::input_at("q", k, format!("joint {} is {}", kin.kind.axis_names()[n], row[n])));
            }
            Ok(fkt_one(kin, row))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m() -> Machine {
        Machine::mikron_ucp710()
    }

    /// The one range rule of given joints: the slack on both ends, NaN
    /// outside, no C range on an endless table; and its text.
    #[test]
    fn outside_ranges_keeps_the_slack_and_names_the_ranges() {
        let mut k = m().kinematics;
        assert_eq!(k.a_range, [-120.0, 30.0]);
        assert_eq!(k.outside_ranges(30.0 + 0.5 * RANGE_SLACK_DEG, 1e6), None);
        assert_eq!(k.outside_ranges(30.0 + 2.0 * RANGE_SLACK_DEG, 0.0), Some(OutsideRanges { tilt: true, c: false }));
        assert_eq!(k.outside_ranges(f64::NAN, f64::NAN), Some(OutsideRanges { tilt: true, c: false }));
        assert_eq!(k.ranges_text("or"), "the A range [-120, 30]°");
        k.c_range = Some([-90.0, 90.0]);
        assert_eq!(k.outside_ranges(0.0, -90.0 - 0.5 * RANGE_SLACK_DEG), None);
        assert_eq!(k.outside_ranges(0.0, 91.0), Some(OutsideRanges { tilt: false, c: true }));
        assert_eq!(k.outside_ranges(0.0, f64::NAN), Some(OutsideRanges { tilt: false, c: true }));
        assert_eq!(k.ranges_text("and"), "the A range [-120, 30]° and the C range [-90, 90]°");
        assert!(Machine::generic_bc_trunnion().kinematics.ranges_text("or").starts_with("the B range"));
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

    #[test]
    fn tool_axis_formula() {
        // ARCHITECTURE.md: u_w = (sin A sin C, sin A cos C, cos A).
        let m = m();
        for &(a, c) in &[(10.0, 0.0), (-35.0, 77.0), (25.0, -150.0), (-100.0, 400.0)] {
            let w = fkt_one(&m.kinematics, &[1.0, 2.0, 3.0, a, c]);
            let (ar, cr): (f64, f64) = (f64::to_radians(a), f64::to_radians(c));
            let expect = [ar.sin() * cr.sin(), ar.sin() * cr.cos(), ar.cos()];
            for n in 0..3 {
                assert!((w[3 + n] - expect[n]).abs() < 1e-15, "{a} {c}: {w:?}");
            }
        }
    }

    #[test]
    fn point_mapping_is_the_architecture_convention() {
        // p_m = P + R_x(A) R_z(C) (W + p_w): at A = C = 0 the workpiece origin is
        // at P + W, so the tool tip there needs G = P + W + L e_z.
        let m = m();
        let k = &m.kinematics;
        let q = ikt(&m, &[[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]], None).unwrap()[0];
        assert!((q[0] - (k.pivot[0] + k.workpiece_origin[0])).abs() < 1e-12);
        assert!((q[2] - (k.pivot[2] + k.workpiece_origin[2] + k.tool_length)).abs() < 1e-12);
        // A = 90°: the workpiece +y axis is carried to machine +z.
        let g = linear_axes(k, [0.0, 1.0, 0.0], 90.0, 0.0);
        let g0 = linear_axes(k, [0.0, 0.0, 0.0], 90.0, 0.0);
        assert!((g[2] - g0[2] - 1.0).abs() < 1e-12 && (g[1] - g0[1]).abs() < 1e-12);
    }

    #[test]
    fn round_trip_random_poses() {
        let m = m();
        let mut g = Lcg(7);
        let mut prev = None;
        for _ in 0..20000 {
            let a = g.range(m.kinematics.a_range[0], m.kinematics.a_range[1]);
            let c = g.range(-180.0, 180.0);
            let (ar, cr) = (a.to_radians(), c.to_radians());
            let row = [
                g.range(-300.0, 300.0),
                g.range(-300.0, 300.0),
                g.range(-200.0, 200.0),
                ar.sin() * cr.sin(),
                ar.sin() * cr.cos(),
                ar.cos(),
            ];
            let q = ikt(&m, &[row], prev).unwrap()[0];
            let back = fkt_one(&m.kinematics, &q);
            for n in 0..3 {
                assert!((back[n] - row[n]).abs() < 1e-9, "{row:?} {back:?}");
                assert!((back[3 + n] - row[3 + n]).abs() < 1e-12, "{row:?} {back:?}");
            }
            assert!(q[3] >= m.kinematics.a_range[0] - 1e-9 && q[3] <= m.kinematics.a_range[1] + 1e-9);
            prev = Some(q);
        }
    }

    #[test]
    fn a_zero_keeps_c() {
        let m = m();
        let prev = [0.0, 0.0, 0.0, 12.0, 73.5];
        let q = ikt(&m, &[[1.0, 2.0, 3.0, 0.0, 0.0, 1.0]], Some(prev)).unwrap()[0];
        assert_eq!(q[4], 73.5);
        assert_eq!(q[3], 0.0);
        // first sample without previous pose: C = 0
        let q = ikt(&m, &[[1.0, 2.0, 3.0, 0.0, 0.0, 1.0]], None).unwrap()[0];
        assert_eq!(q[4], 0.0);
    }

    #[test]
    fn c_unwraps_across_180() {
        let m = m();
        let a = -20f64.to_radians();
        let rows: Vec<[f64; 6]> = (0..200)
            .map(|n| {
                let c = (170.0 + n as f64 * 2.0).to_radians(); // 170° → 568°
                [0.0, 0.0, 0.0, a.sin() * c.sin(), a.sin() * c.cos(), a.cos()]
            })
            .collect();
        let q = ikt(&m, &rows, Some([0.0, 0.0, 0.0, -20.0, 170.0])).unwrap();
        for w in q.windows(2) {
            assert!((w[1][4] - w[0][4]).abs() < 2.0 + 1e-9, "{:?}", w);
            assert!((w[1][3] - w[0][3]).abs() < 1e-9);
        }
        assert!((q[199][4] - 568.0).abs() < 1e-9, "{}", q[199][4]);
    }

    #[test]
    fn branch_closest_to_previous() {
        let m = m();
        // u in the workpiece y-z plane: A = +20, C = 0 or A = -20, C = 180.
        let u = [0.0, 20f64.to_radians().sin(), 20f64.to_radians().cos()];
        let q = ikt(&m, &[[0.0, 0.0, 0.0, u[0], u[1], u[2]]], None).unwrap()[0];
        assert!((q[3] - 20.0).abs() < 1e-12 && q[4].abs() < 1e-12);
        let q = ikt(&m, &[[0.0, 0.0, 0.0, u[0], u[1], u[2]]], Some([0.0, 0.0, 0.0, -15.0, 170.0])).unwrap()[0];
        assert!((q[3] + 20.0).abs() < 1e-12 && (q[4] - 180.0).abs() < 1e-12);
        // A = +40 is outside [-120, 30]: the negative branch is forced.
        let u = [0.0, 40f64.to_radians().sin(), 40f64.to_radians().cos()];
        let q = ikt(&m, &[[0.0, 0.0, 0.0, u[0], u[1], u[2]]], None).unwrap()[0];
        assert!((q[3] + 40.0).abs() < 1e-12 && (q[4].abs() - 180.0).abs() < 1e-12);
    }

    #[test]
    fn unreachable_names_the_sample() {
        let m = m();
        let mut rows = vec![[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]; 5];
        rows[3] = [0.0, 0.0, 0.0, 0.0, 0.0, -1.0]; // A = 180°, outside [-120, 30]
        match ikt(&m, &rows, None) {
            Err(OgaError::Unreachable { sample, .. }) => assert_eq!(sample, 3),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_axis_is_rejected() {
        let m = m();
        let rows = [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.5, 0.5]];
        let e = ikt(&m, &rows, None).unwrap_err().to_string();
        assert!(e.contains("sample 1"), "{e}");
        let rows = [[f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0]];
        assert!(ikt(&m, &rows, None).unwrap_err().to_string().contains("sample 0"));
    }

    #[test]
    fn c_range_is_respected() {
        let mut m = m();
        m.kinematics.c_range = Some([-90.0, 90.0]);
        let a = 20f64.to_radians();
        let c = 135f64.to_radians(); // needs C = 135 (out) or A = -20, C = -45 (in)
        let q = ikt(&m, &[[0.0, 0.0, 0.0, a.sin() * c.sin(), a.sin() * c.cos(), a.cos()]], None).unwrap()[0];
        assert!((q[3] + 20.0).abs() < 1e-9 && (q[4] + 45.0).abs() < 1e-9, "{q:?}");
    }
}
