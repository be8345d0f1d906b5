//! The rotary joints of a whole tool path, chosen at once.
//!
//! Every programmed tool axis has up to two IKT solutions inside the A range
//! (the A sign branches of [`crate::kinematics::rotary_candidates`]) and, for
//! each, one C per winding (C + 360°·n). Taking at every block the solution
//! nearest to the previous one (the greedy chain) can run into the end of the
//! A range on one branch and then has to jump to the other branch between two
//! blocks: the table swings A and C by tens of degrees across that block and the
//! interpolated tool axis leaves the programmed one (a *flip*). A flip is often
//! avoidable by starting on the other branch.
//!
//! # Method
//! A shortest path (Viterbi) over the per-block candidates. States: the
//! candidates of a block (for a C range, one state per winding inside it; for
//! an endless table C is unwrapped to the multiple of 360° nearest to the
//! predecessor's C, which minimises every later |ΔC| too). The cost of a move
//! block k−1 → k is lexicographic:
//! 1. whether it is a flip: the joint-linear interpolation of the move leaves
//!    the great circle (slerp) of the programmed axes by more than
//!    `flip_tolerance` at t = 1/4, 1/2 or 3/4 of the move (the planner passes
//!    its axis tolerance, at least [`FLIP_MIN_DEG`]);
//! 2. the joint motion |ΔA| + |ΔC| in degrees.
//!
//! A pose with no candidate costs infinity (the path is refused, naming the
//! block). So the chosen path has the fewest flips any choice allows, and
//! among those the least rotary motion; the flips that remain are returned
//! with their blocks for the planner to refuse or to plan as a retract.
//! Ties go to the lower candidate index (A ≥ 0 first): deterministic.

use crate::errors::{OgaError, Result};
use crate::kinematics::RotaryCandidate;

/// The least flip tolerance, degrees: a move is a flip only when its
/// joint-linear axis leaves the programmed great circle by at least this. A
/// branch swap swings the tool axis by degrees to tens of degrees; a C turn
/// near the pole (A ≈ 0, where C hardly moves the axis) or an ordinary C step
/// deviates by tenths of a degree and is the tolerance gate's business, not a
/// flip.
pub const FLIP_MIN_DEG: f64 = 1.0;

/// One flip of the chosen path: the move from block `block − 1` to `block`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flip {
    pub block: usize,
    /// Largest angle of the joint-linear tool axis from the slerp of the
    /// programmed axes over the move, degrees.
    pub deviation_deg: f64,
}

/// The chosen joints: (A, C) per block in degrees (C unwrapped), and the
/// flips left.
#[derive(Debug, Clone, PartialEq)]
pub struct RotaryPath {
    pub joints: Vec<(f64, f64)>,
    pub flips: Vec<Flip>,
}

/// The choice problem: programmed unit axes per block, their candidates, the
/// C range (None: endless), the pose before block 0 and the flip tolerance.
pub struct RotaryProblem<'a> {
    pub axes: &'a [[f64; 3]],
    pub candidates: &'a [Vec<RotaryCandidate>],
    pub c_range: Option<[f64; 2]>,
    pub start: (f64, f64),
    /// Radians.
    pub flip_tolerance: f64,
    /// Tool axis of (A, C) in degrees, for the machine kind at hand.
    pub axis_of: fn(f64, f64) -> [f64; 3],
}

#[derive(Debug, Clone, Copy)]
struct State {
    a: f64,
    c: f64,
    free_c: bool,
    /// The winding is fixed (a C range), not unwrapped to the predecessor.
    fixed_c: bool,
    flips: u32,
    motion: f64,
    back: usize,
    deviation: f64,
}

fn unwrap_near(c: f64, prev: f64) -> f64 {
    c + 360.0 * ((prev - c) / 360.0).round()
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Angle between two vectors, radians (atan2 form: accurate for small angles).
pub fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    dot(c, c).sqrt().atan2(dot(a, b))
}

/// Slerp of unit vectors u0 → u1 at t (normalised linear interpolation when
/// they are parallel).
pub fn slerp(u0: [f64; 3], u1: [f64; 3], t: f64) -> [f64; 3] {
    let th = angle(u0, u1);
    let (w0, w1) = if th < 1e-9 {
        (1.0 - t, t)
    } else {
        let st = th.sin();
        (((1.0 - t) * th).sin() / st, (t * th).sin() / st)
    };
    let v = [w0 * u0[0] + w1 * u1[0], w0 * u0[1] + w1 * u1[1], w0 * u0[2] + w1 * u1[2]];
    let n = dot(v, v).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

/// Largest angle (radians) of the joint-linear axis (a0, c0) → (a1, c1) from
/// the slerp u0 → u1, at t = 1/4, 1/2, 3/4.
pub fn joint_linear_deviation(
    axis_of: fn(f64, f64) -> [f64; 3],
    u0: [f64; 3],
    u1: [f64; 3],
    from: (f64, f64),
    to: (f64, f64),
) -> f64 {
    [0.25, 0.5, 0.75]
        .into_iter()
        .map(|t| {
            let q = axis_of(from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1));
            angle(q, slerp(u0, u1, t))
        })
        .fold(0.0, f64::max)
}

impl RotaryProblem<'_> {
    /// States of block k reached from a predecessor with C = `c_prev`.
    fn c_values(&self, cand: &RotaryCandidate, out: &mut Vec<(f64, bool)>) {
        out.clear();
        match self.c_range {
            None => out.push((cand.c, false)),
            Some([lo, hi]) => {
                if cand.free_c {
                    out.push((0.0, false));
                    return;
                }
                let slack = crate::kinematics::RANGE_SLACK_DEG;
                let mut c = cand.c + 360.0 * ((lo - cand.c) / 360.0).ceil();
                if c - 360.0 >= lo - slack {
                    c -= 360.0;
                }
                while c <= hi + slack {
                    out.push((c, true));
                    c += 360.0;
                }
            }
        }
    }

    /// The shortest path (see the module doc). Errors: a block without any
    /// candidate (`Unreachable`, sample = block index), or a C range no
    /// winding of a candidate fits.
    pub fn solve(&self) -> Result<RotaryPath> {
        let n = self.axes.len();
        assert_eq!(n, self.candidates.len());
        let mut layers: Vec<Vec<State>> = Vec::with_capacity(n);
        let mut cs = Vec::new();
        for k in 0..n {
            let mut layer = Vec::new();
            for cand in &self.candidates[k] {
                self.c_values(cand, &mut cs);
                for &(c, fixed_c) in &cs {
                    layer.push(State {
                        a: cand.a,
                        c,
                        free_c: cand.free_c,
                        fixed_c,
                        flips: u32::MAX,
                        motion: f64::INFINITY,
                        back: usize::MAX,
                        deviation: 0.0,
                    });
                }
            }
            if layer.is_empty() {
                return Err(OgaError::Unreachable {
                    sample: k,
                    message: "no IKT solution inside the A and C ranges".into(),
                });
            }
            if k == 0 {
                for st in &mut layer {
                    let c = if st.free_c {
                        self.start.1
                    } else if st.fixed_c {
                        st.c
                    } else {
                        unwrap_near(st.c, self.start.1)
                    };
                    st.c = c;
                    st.flips = 0;
                    st.motion = (st.a - self.start.0).abs() + (c - self.start.1).abs();
                }
            } else {
                let prev = &layers[k - 1];
                let (u0, u1) = (self.axes[k - 1], self.axes[k]);
                let cand_c: Vec<f64> = layer.iter().map(|s| s.c).collect();
                for (st, &c_cand) in layer.iter_mut().zip(&cand_c) {
                    for (i, p) in prev.iter().enumerate() {
                        if p.flips == u32::MAX {
                            continue;
                        }
                        let c = if st.free_c {
                            p.c
                        } else if st.fixed_c {
                            c_cand
                        } else {
                            unwrap_near(c_cand, p.c)
                        };
                        let dev = joint_linear_deviation(self.axis_of, u0, u1, (p.a, p.c), (st.a, c));
                        let flips = p.flips + u32::from(dev > self.flip_tolerance);
                        let motion = p.motion + (st.a - p.a).abs() + (c - p.c).abs();
                        if flips < st.flips || (flips == st.flips && motion < st.motion) {
                            st.flips = flips;
                            st.motion = motion;
                            st.back = i;
                            st.c = c;
                            st.deviation = dev;
                        }
                    }
                }
                if layer.iter().all(|s| s.flips == u32::MAX) {
                    return Err(OgaError::Unreachable {
                        sample: k,
                        message: "no IKT solution inside the C range continues the path".into(),
                    });
                }
            }
            layers.push(layer);
        }
        let last = &layers[n - 1];
        let mut best = 0;
        for (i, s) in last.iter().enumerate() {
            let b = &last[best];
            if s.flips < b.flips || (s.flips == b.flips && s.motion < b.motion) {
                best = i;
            }
        }
        let mut joints = vec![(0.0, 0.0); n];
        let mut flips = Vec::new();
        let mut i = best;
        for k in (0..n).rev() {
            let s = &layers[k][i];
            joints[k] = (s.a, s.c);
            if k > 0 && s.deviation > self.flip_tolerance {
                flips.push(Flip { block: k, deviation_deg: s.deviation.to_degrees() });
            }
            i = s.back;
        }
        flips.reverse();
        Ok(RotaryPath { joints, flips })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{rotary_candidates, KinematicsKind};

    /// u(A, C) of the Mikron's A/C table, the machine of these tests.
    fn axis_of_rotary(a: f64, c: f64) -> [f64; 3] {
        KinematicsKind::TableAc.tool_axis(a, c)
    }
    use crate::machine::Machine;

    /// Tool axes in the workpiece y-z plane, u = (0, s, √(1 − s²)).
    fn yz_axes(s: &[f64]) -> Vec<[f64; 3]> {
        s.iter().map(|&s| [0.0, s, (1.0 - s * s).sqrt()]).collect()
    }

    /// The planner's criterion: the default axis gate, at least FLIP_MIN_DEG.
    fn solve(m: &Machine, axes: &[[f64; 3]], start: (f64, f64)) -> Result<RotaryPath> {
        let cands: Vec<_> = axes.iter().map(|u| rotary_candidates(&m.kinematics, *u)).collect();
        RotaryProblem {
            axes,
            candidates: &cands,
            c_range: m.kinematics.c_range,
            start,
            flip_tolerance: crate::program::DEFAULT_AXIS_TOLERANCE_DEG.max(FLIP_MIN_DEG).to_radians(),
            axis_of: axis_of_rotary,
        }
        .solve()
    }

    /// The greedy chain of `rotary_axes` (nearest to the previous pose).
    fn greedy(m: &Machine, axes: &[[f64; 3]], start: (f64, f64)) -> Vec<(f64, f64)> {
        let mut p = start;
        axes.iter()
            .map(|u| {
                p = crate::kinematics::rotary_axes(&m.kinematics, *u, p.0, p.1).unwrap();
                p
            })
            .collect()
    }

    #[test]
    fn avoidable_flip_is_avoided() {
        // u_y from 0.2 to 0.6 on the Mikron (A in [−120°, 30°]): the A ≥ 0
        // branch (C = 0) ends at u_y = 0.5 (A = 30°); the greedy chain starts
        // there and jumps; the A ≤ 0 branch (C = 180°) covers the whole path.
        let m = Machine::mikron_ucp710();
        let s: Vec<f64> = (0..=40).map(|n| 0.2 + 0.01 * n as f64).collect();
        let axes = yz_axes(&s);
        let g = greedy(&m, &axes, (0.0, 0.0));
        let jumps = g.windows(2).filter(|w| (w[1].1 - w[0].1).abs() > 90.0).count();
        assert_eq!(jumps, 1, "the greedy chain flips once: {g:?}");
        let p = solve(&m, &axes, (0.0, 0.0)).unwrap();
        assert!(p.flips.is_empty(), "{:?}", p.flips);
        for (k, &(a, c)) in p.joints.iter().enumerate() {
            assert!(a <= 0.0 && (c.abs() - 180.0).abs() < 1e-9, "block {k}: {a} {c}");
            let back = axis_of_rotary(a, c);
            assert!(angle(back, axes[k]) < 1e-12);
        }
    }

    #[test]
    fn unavoidable_flip_is_reported_with_its_block() {
        // The flip_needed.cl axes: u = (sin 3°, s, ·), s from −0.68 to 0.45,
        // passing 3° from the vertical, on the Mikron with C in [−90°, 90°].
        // For s < 0 only A ≤ 0 has its C in the range (C in (−90°, 0°)), for
        // s > 0 only A ≥ 0 (C in (0°, 90°)): one branch swap is needed, with
        // the table turning C by 150° to 180° across one move.
        let mut m = Machine::mikron_ucp710();
        m.kinematics.c_range = Some([-90.0, 90.0]);
        let side = 3f64.to_radians().sin();
        let s: Vec<f64> = (0..=113).map(|n| -0.68 + 0.01 * n as f64).collect();
        let axes: Vec<[f64; 3]> = s.iter().map(|&s| [side, s, (1.0 - side * side - s * s).sqrt()]).collect();
        let p = solve(&m, &axes, (0.0, 0.0)).unwrap();
        assert_eq!(p.flips.len(), 1, "{:?}", p.flips);
        let f = p.flips[0];
        // The swap moves A from about −3° to +3°: the joint-linear axis passes
        // near the vertical while every programmed axis (and their slerp)
        // stays 3° from it.
        assert!(f.deviation_deg > 2.0, "{f:?}");
        // Where s changes sign, the only place both branches meet (at s = 0
        // they reach with C = ±90°, the ends of the range).
        assert!(s[f.block - 1] < 1e-9 && s[f.block] > -1e-9, "{f:?}");
        let (q0, q1) = (p.joints[f.block - 1], p.joints[f.block]);
        assert!(q0.0 < 0.0 && q1.0 > 0.0 && (q1.1 - q0.1).abs() > 150.0, "{q0:?} -> {q1:?}");
        for (k, w) in p.joints.windows(2).enumerate() {
            assert!(w[1].1 >= -90.0 - 1e-9 && w[1].1 <= 90.0 + 1e-9, "{k}: {w:?}");
            if k + 1 != f.block {
                // On one branch: A and C move little between blocks.
                assert!((w[1].0 - w[0].0).abs() < 1.0 && (w[1].1 - w[0].1).abs() < 20.0, "{k}: {w:?}");
            }
        }
    }

    #[test]
    fn c_turn_at_the_pole_is_not_a_flip() {
        // u = (0, s, ·), s from −0.68 to 0.52 on the Mikron (endless C): the
        // C = 0 branch covers u_y ≤ 0.5 (A ≤ 30°), the C = 180° branch
        // u_y ≥ −0.5; the table turns C by 180° where the path crosses the
        // pole (s = 0 → 0.01, A ≈ 0.6°), which moves the tool axis by 0.4° off
        // the great circle: a C turn the gate judges, not a flip.
        let m = Machine::mikron_ucp710();
        let s: Vec<f64> = (0..=120).map(|n| -0.68 + 0.01 * n as f64).collect();
        let axes = yz_axes(&s);
        let p = solve(&m, &axes, (0.0, 0.0)).unwrap();
        assert!(p.flips.is_empty(), "{:?}", p.flips);
        let turns: Vec<usize> = (1..axes.len()).filter(|&k| (p.joints[k].1 - p.joints[k - 1].1).abs() > 1e-9).collect();
        assert_eq!(turns.len(), 1, "{turns:?}");
        let k = turns[0];
        assert!(s[k - 1].abs() < 1e-9 || s[k].abs() < 1e-9, "turn at block {k}: s {} -> {}", s[k - 1], s[k]);
        assert!(((p.joints[k].1 - p.joints[k - 1].1).abs() - 180.0).abs() < 1e-9);
        let dev = joint_linear_deviation(axis_of_rotary, axes[k - 1], axes[k], p.joints[k - 1], p.joints[k]);
        assert!(dev.to_degrees() > 0.1 && dev.to_degrees() < FLIP_MIN_DEG, "{}", dev.to_degrees());
        for (k, &(a, c)) in p.joints.iter().enumerate() {
            assert!(angle(axis_of_rotary(a, c), axes[k]) < 1e-12, "block {k}");
        }
    }

    #[test]
    fn crossing_the_pole_is_not_a_flip() {
        // u_y from −0.3 to 0.3 through the vertical: A changes sign on C = 0.
        let m = Machine::mikron_ucp710();
        let s: Vec<f64> = (0..=60).map(|n| -0.3 + 0.01 * n as f64).collect();
        let p = solve(&m, &yz_axes(&s), (0.0, 0.0)).unwrap();
        assert!(p.flips.is_empty());
        assert!(p.joints.iter().all(|&(_, c)| c.abs() < 1e-9), "{:?}", p.joints);
    }

    #[test]
    fn endless_c_unwraps_and_bounded_c_keeps_its_windings() {
        let mut m = Machine::mikron_ucp710();
        // A = −20°, C turning from 0 to 700° in 5° steps.
        let axes: Vec<[f64; 3]> = (0..=140).map(|n| axis_of_rotary(-20.0, 5.0 * n as f64)).collect();
        let p = solve(&m, &axes, (0.0, 0.0)).unwrap();
        assert!(p.flips.is_empty());
        assert!((p.joints[140].1 - 700.0).abs() < 1e-9, "{:?}", p.joints[140]);
        // With C in [−360°, 360°] (720° of travel) the whole 700° turn fits on
        // one branch when it starts at the winding C = −360°: no flip.
        m.kinematics.c_range = Some([-360.0, 360.0]);
        let p = solve(&m, &axes, (0.0, 0.0)).unwrap();
        assert!(p.flips.is_empty(), "{:?}", p.flips);
        assert!((p.joints[0].1 + 360.0).abs() < 1e-9 && (p.joints[140].1 - 340.0).abs() < 1e-9);
        assert!(p.joints.iter().all(|&(a, _)| (a + 20.0).abs() < 1e-9));
        // With C in [−300°, 300°] no winding of one branch covers 700°: one
        // swap to the other branch (A = +20°, C − 180°), inside the range.
        m.kinematics.c_range = Some([-300.0, 300.0]);
        let p = solve(&m, &axes, (0.0, 0.0)).unwrap();
        assert_eq!(p.flips.len(), 1, "{:?}", p.flips);
        assert!(p.flips[0].deviation_deg > 10.0, "{:?}", p.flips);
        assert!(p.joints.iter().all(|&(_, c)| (-300.0 - 1e-9..=300.0 + 1e-9).contains(&c)));
        for (k, &(a, c)) in p.joints.iter().enumerate() {
            assert!(angle(axis_of_rotary(a, c), axes[k]) < 1e-9, "block {k}");
        }
    }

    #[test]
    fn unreachable_names_the_block() {
        let m = Machine::mikron_ucp710();
        let axes = vec![[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];
        match solve(&m, &axes, (0.0, 0.0)) {
            Err(OgaError::Unreachable { sample, .. }) => assert_eq!(sample, 2),
            other => panic!("{other:?}"),
        }
    }
}
