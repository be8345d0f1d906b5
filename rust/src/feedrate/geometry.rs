//! Step 1 of the plan (module docs of `feedrate`): the tool path through the
//! blocks, parametrised by C_L arc length (1.11), and its joint path q(s) by
//! the IKT.

use crate::errors::{OgaError, Result};
use crate::kinematics;
use crate::machine::{AxisId, Machine};
use crate::spline;

use super::{Interpolation, Motion, MM_S_PER_M_MIN};

/// The tool path through the blocks, parametrised by C_L arc length (1.11):
/// the G1 polyline with slerped tool axes, or the spline of [`crate::spline`].
#[derive(Debug, Clone)]
pub struct Path {
    pub(super) cl: Vec<[f64; 3]>,
    pub(super) u: Vec<[f64; 3]>,
    pub(super) theta: Vec<f64>,
    pub(super) cum: Vec<f64>,
    /// Feed of segment i (vertex i → i+1), mm/s: the block's feed, or for
    /// a rapid the rapid path speed.
    pub(super) feed: Vec<f64>,
    /// Motion of segment i (the block it ends at).
    pub(super) motion: Vec<Motion>,
    /// Toolpath row of each vertex (repeated blocks are skipped).
    pub(super) row: Vec<usize>,
    /// Spline mode: the fitted spline (`cum` is then its arc length).
    pub(super) spline: Option<spline::Spline>,
    /// A joint program's (T, C) per vertex (T = A or B), degrees, when the
    /// joint path follows the program (`PlanOptions::follow_joints`): T and C
    /// then come from the joint spline, or linearly between the vertices in
    /// linear mode, instead of the IKT of the interpolated tool axis.
    pub(super) vertex_joints: Option<Vec<[f64; 2]>>,
    /// The machine's kinematics kind: u(T, C) of the splined joints.
    pub(super) kind: crate::kinematics::KinematicsKind,
}

/// (A, C) before the first block: a start on the A = 0 singularity takes the
/// C of the first tilted block, so that the joint path is continuous.
pub(super) fn start_pose(kin: &crate::machine::Kinematics, u: &[[f64; 3]]) -> (f64, f64) {
    if let Some(u) = u.iter().find(|u| (u[0] * u[0] + u[1] * u[1]).sqrt() >= kinematics::SINGULAR_SIN_A) {
        if let Some((_, c)) = kinematics::rotary_axes(kin, *u, 0.0, 0.0) {
            return (0.0, c);
        }
    }
    (0.0, 0.0)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    // atan2 form: accurate for small and large angles.
    let c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let sn = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let cs = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    sn.atan2(cs)
}

impl Path {
    /// `rows`: [x, y, z, i, j, k] per block (mm, workpiece frame); `feed`: per
    /// block feed in m/min (NaN = programmed), the feed of the move *to* that
    /// block; `motion`: per block, the kind of that move (a rapid ignores
    /// its feed and runs at the rapid rate of `machine`); `joints`: (A, C)
    /// per block in degrees when the caller chose them (else the IKT chain
    /// nearest to the previous block). `follow_joints` (with `joints`): the
    /// joint path is the program's own (see [`Path::vertex_joints`]). Errors
    /// name the row.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        machine: &Machine,
        rows: &[[f64; 6]],
        feed: &[f64],
        motion: &[Motion],
        programmed_m_min: f64,
        interpolation: Interpolation,
        joints: Option<&[[f64; 2]]>,
        follow_joints: bool,
    ) -> Result<Path> {
        let kin = &machine.kinematics;
        const NAME: &str = "toolpath";
        if !(programmed_m_min.is_finite() && programmed_m_min > 0.0) {
            return Err(OgaError::input("feed", format!("programmed feed must be > 0 m/min, got {programmed_m_min}")));
        }
        if feed.len() != rows.len() {
            return Err(OgaError::input("feed", format!("{} feeds for {} blocks", feed.len(), rows.len())));
        }
        if motion.len() != rows.len() {
            return Err(OgaError::input("motion", format!("{} motions for {} blocks", motion.len(), rows.len())));
        }
        if rows.len() < 2 {
            return Err(OgaError::input(NAME, format!("needs at least 2 blocks, got {}", rows.len())));
        }
        let mut p = Path {
            cl: Vec::new(),
            u: Vec::new(),
            theta: Vec::new(),
            cum: vec![0.0],
            feed: Vec::new(),
            motion: Vec::new(),
            row: Vec::new(),
            spline: None,
            vertex_joints: None,
            kind: kin.kind,
        };
        for (r, row) in rows.iter().enumerate() {
            if let Some(n) = row[..3].iter().position(|v| !v.is_finite()) {
                return Err(OgaError::input_at(
                    NAME,
                    r,
                    format!("C_L coordinate {} is {}", ["x", "y", "z"][n], row[n]),
                ));
            }
            let u = kinematics::unit_axis([row[3], row[4], row[5]], NAME, r)?;
            let f = if feed[r].is_nan() || motion[r] == Motion::Rapid { programmed_m_min } else { feed[r] };
            if !(f.is_finite() && f > 0.0) {
                return Err(OgaError::input_at(NAME, r, format!("feed must be > 0 m/min, got {f}")));
            }
            let cl = [row[0], row[1], row[2]];
            if let (Some(&last), Some(&lu)) = (p.cl.last(), p.u.last()) {
                let d = dist(cl, last);
                let th = angle(lu, u);
                if d <= 1e-9 {
                    if th <= 1e-9 {
                        continue; // repeated block
                    }
                    return Err(OgaError::input_at(
                        NAME,
                        r,
                        format!("tool-axis change of {:.6}° without C_L motion: s is the C_L arc length (1.11), a pure reorientation cannot be parametrised", th.to_degrees()),
                    ));
                }
                if th > 179.0f64.to_radians() {
                    return Err(OgaError::input_at(
                        NAME,
                        r,
                        format!(
                            "tool axis turns by {:.3}° in one block; the interpolation is undefined",
                            th.to_degrees()
                        ),
                    ));
                }
                p.theta.push(th);
                p.cum.push(p.cum.last().unwrap() + d);
                p.feed.push(f * MM_S_PER_M_MIN);
                p.motion.push(motion[r]);
            }
            p.cl.push(cl);
            p.u.push(u);
            p.row.push(r);
        }
        if p.cl.len() < 2 {
            return Err(OgaError::input(NAME, "zero-length path: every block has the same C_L"));
        }
        if let Interpolation::Spline(o) = interpolation {
            let ok = |v: f64| v.is_finite() && v >= 0.0;
            if !(ok(o.tolerance) && ok(o.corner_deg) && ok(o.axis_tolerance_deg)) {
                return Err(OgaError::input(
                    "spline",
                    format!(
                        "tolerance (mm), corner angle and axis tolerance (deg) must be finite and >= 0, got {}, {}, {}",
                        o.tolerance, o.corner_deg, o.axis_tolerance_deg
                    ),
                ));
            }
            // The orientation is splined in joint space: A and C of the A/C
            // table (IKT of the block axes, chained, C unwrapped), u = u(A, C).
            // A spline of the u components would pass beside the A = 0 pole,
            // where C = atan2(i, j) turns arbitrarily fast.
            let (mut pa, mut pc) = start_pose(kin, &p.u);
            let mut pts = Vec::with_capacity(p.cl.len());
            for (v, (c, u)) in p.cl.iter().zip(&p.u).enumerate() {
                let (a, cc) = match joints {
                    Some(j) => (j[p.row[v]][0], j[p.row[v]][1]),
                    None => kinematics::rotary_axes(kin, *u, pa, pc).ok_or_else(|| OgaError::Unreachable {
                        sample: p.row[v],
                        message: format!(
                            "tool axis u = ({:.9}, {:.9}, {:.9}) is outside the {}/C ranges",
                            u[0],
                            u[1],
                            u[2],
                            kin.kind.tilt_name()
                        ),
                    })?,
                };
                (pa, pc) = (a, cc);
                pts.push([c[0], c[1], c[2], a.to_radians(), cc.to_radians(), 0.0]);
            }
            // Rapids are straight (C_L line, the tool axis between its block
            // values): both ends of a rapid are spline breaks.
            let mut forced = vec![false; pts.len()];
            for (sgm, m) in p.motion.iter().enumerate() {
                if *m == Motion::Rapid {
                    forced[sgm] = true;
                    forced[sgm + 1] = true;
                }
            }
            let axis_of_joints = |v: &[f64; 6]| kin.kind.tool_axis_rad(v[3], v[4]);
            let sp = spline::fit_with_breaks(&pts, &o, &axis_of_joints, &forced);
            let mut cum = Vec::with_capacity(pts.len());
            cum.push(0.0);
            for seg in &sp.segments {
                cum.push(cum.last().unwrap() + seg.len);
            }
            p.cum = cum;
            p.spline = Some(sp);
        }
        if let (true, Some(j)) = (follow_joints, joints) {
            p.vertex_joints = Some(p.row.iter().map(|&r| j[r]).collect());
        }
        p.rapid_speeds(machine, joints)?;
        Ok(p)
    }

    /// Sets the feed of every rapid segment to its rapid path speed: the
    /// fastest traverse of the block's joint chord Δq with no axis over its
    /// rapid rate, length / max_a(|Δq_a| / rapid_a) (exact for a straight
    /// move at fixed orientation; the V^max caps of the plan hold in any
    /// case). The joints of the blocks are the caller's `joints` when given
    /// (the branch and winding `crate::program` chose), else the IKT chain.
    fn rapid_speeds(&mut self, machine: &Machine, joints: Option<&[[f64; 2]]>) -> Result<()> {
        if !self.motion.contains(&Motion::Rapid) {
            return Ok(());
        }
        let kin = &machine.kinematics;
        let rate: Vec<f64> = AxisId::ALL.iter().map(|&id| machine.axis(id).rapid_internal()).collect();
        let (mut pa, mut pc) = start_pose(kin, &self.u);
        let mut q = Vec::with_capacity(self.cl.len());
        for (v, (c, u)) in self.cl.iter().zip(&self.u).enumerate() {
            let qv = match joints {
                Some(j) => {
                    let [a, cc] = j[self.row[v]];
                    let x = kinematics::linear_axes(kin, *c, a, cc);
                    [x[0], x[1], x[2], a, cc]
                }
                None => kinematics::ikt_one(kin, &[c[0], c[1], c[2], u[0], u[1], u[2]], pa, pc, self.row[v])?,
            };
            (pa, pc) = (qv[3], qv[4]);
            q.push(qv);
        }
        for sgm in 0..self.n_seg() {
            if self.motion[sgm] != Motion::Rapid {
                continue;
            }
            let t = (0..5).map(|a| (q[sgm + 1][a] - q[sgm][a]).abs() / rate[a]).fold(0.0, f64::max);
            let len = self.cum[sgm + 1] - self.cum[sgm];
            self.feed[sgm] = if t > 0.0 { len / t } else { rate[..3].iter().cloned().fold(f64::INFINITY, f64::min) };
        }
        Ok(())
    }

    /// Max distance of the interpolated C_L from the block chords, mm.
    pub fn max_deviation(&self) -> f64 {
        self.spline.as_ref().map_or(0.0, |s| s.max_deviation)
    }

    /// Max angle of the interpolated tool axis from the blocks' linear
    /// interpolation, degrees.
    pub fn max_axis_deviation(&self) -> f64 {
        // Segments interpolated by slerp follow the blocks' great circle.
        self.spline.as_ref().map_or(0.0, |sp| {
            (0..sp.segments.len())
                .filter(|&s| !self.slerp_segment(sp, s))
                .map(|s| sp.axis_deviation[s])
                .fold(0.0, f64::max)
                .to_degrees()
        })
    }

    /// Vertices where the path may have a kink (every vertex when linear).
    pub(super) fn is_break(&self, v: usize) -> bool {
        self.spline.as_ref().map_or(true, |s| s.breaks[v])
    }

    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap()
    }

    pub(super) fn n_seg(&self) -> usize {
        self.feed.len()
    }

    /// Highest segment feed over the arc lengths [s0, s1], mm/s.
    pub(super) fn max_feed_between(&self, s0: f64, s1: f64) -> f64 {
        // segments with cum[seg] < s1 and cum[seg + 1] > s0
        let ends = &self.cum[1..];
        let first = ends.partition_point(|&c| c <= s0).min(self.n_seg() - 1);
        let last = ends.partition_point(|&c| c < s1).clamp(first, self.n_seg() - 1);
        self.feed[first..=last].iter().cloned().fold(0.0, f64::max)
    }

    /// Segment index for `s`, walking forward from `seg` (s non-decreasing).
    #[inline]
    pub(super) fn seek(&self, mut seg: usize, s: f64) -> usize {
        while seg + 1 < self.n_seg() && self.cum[seg + 1] < s {
            seg += 1;
        }
        seg
    }

    /// [x, y, z, i, j, k] at arc length s on segment `seg`.
    #[inline]
    pub(super) fn eval(&self, seg: usize, s: f64) -> [f64; 6] {
        if let Some(sp) = &self.spline {
            if self.slerp_segment(sp, seg) {
                return self.eval_linear(seg, s);
            }
            let v = sp.segments[seg].eval_arc(s - self.cum[seg]);
            let u = self.kind.tool_axis_rad(v[3], v[4]);
            return [v[0], v[1], v[2], u[0], u[1], u[2]];
        }
        self.eval_linear(seg, s)
    }

    /// A spline-mode segment kept linear (`spline::Spline::linear`) on a
    /// cutting move of a tool-axis program: it is interpolated as in linear
    /// mode (C_L line, u by slerp), the programmed interpolation that the
    /// plan's gate checks. Joint-linear A and C there would leave the great
    /// circle of the two block axes: 0.64° on a 7° reorientation at A ≈ 12°
    /// with C turning 30°, over the 0.5° gate, so such a program was refused.
    /// Joint programs keep their joint-linear blocks, rapids their joint chord.
    #[inline]
    fn slerp_segment(&self, sp: &spline::Spline, seg: usize) -> bool {
        sp.linear[seg] && self.vertex_joints.is_none() && self.motion[seg] != Motion::Rapid
    }

    /// [`Path::eval`] of linear mode on segment `seg`.
    #[inline]
    fn eval_linear(&self, seg: usize, s: f64) -> [f64; 6] {
        let len = self.cum[seg + 1] - self.cum[seg];
        let t = ((s - self.cum[seg]) / len).clamp(0.0, 1.0);
        let (a, b) = (self.cl[seg], self.cl[seg + 1]);
        if let Some(vj) = &self.vertex_joints {
            // A joint program in linear mode: T and C linear over the block.
            let (q0, q1) = (vj[seg], vj[seg + 1]);
            let u = self
                .kind
                .tool_axis_rad((q0[0] + t * (q1[0] - q0[0])).to_radians(), (q0[1] + t * (q1[1] - q0[1])).to_radians());
            return [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]), u[0], u[1], u[2]];
        }
        let (u0, u1) = (self.u[seg], self.u[seg + 1]);
        let th = self.theta[seg];
        let (w0, w1) = if th < 1e-9 {
            (1.0 - t, t)
        } else {
            let st = th.sin();
            (((1.0 - t) * th).sin() / st, (t * th).sin() / st)
        };
        let mut u = [w0 * u0[0] + w1 * u1[0], w0 * u0[1] + w1 * u1[1], w0 * u0[2] + w1 * u1[2]];
        let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        u = [u[0] / n, u[1] / n, u[2] / n];
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]), u[0], u[1], u[2]]
    }

    /// A joint program's joint position at arc length s on segment `seg`
    /// (None when the path does not follow program joints): A and C from the
    /// joint spline, or linear over the block in linear mode; X, Y, Z put
    /// C_L there. The spline may overshoot between blocks: leaving the A or
    /// C range is an error naming the block.
    pub(super) fn programmed_joints(&self, machine: &Machine, seg: usize, s: f64) -> Result<Option<[f64; 5]>> {
        let Some(vj) = &self.vertex_joints else { return Ok(None) };
        let kin = &machine.kinematics;
        let (cl, a, c) = match &self.spline {
            Some(sp) => {
                let v = sp.segments[seg].eval_arc(s - self.cum[seg]);
                ([v[0], v[1], v[2]], v[3].to_degrees(), v[4].to_degrees())
            }
            None => {
                let v = self.eval(seg, s);
                let t = ((s - self.cum[seg]) / (self.cum[seg + 1] - self.cum[seg])).clamp(0.0, 1.0);
                let (q0, q1) = (vj[seg], vj[seg + 1]);
                ([v[0], v[1], v[2]], q0[0] + t * (q1[0] - q0[0]), q0[1] + t * (q1[1] - q0[1]))
            }
        };
        if kin.outside_ranges(a, c).is_some() {
            return Err(OgaError::Unreachable {
                sample: self.row[seg + 1],
                message: format!(
                    "(on the move to this block, s = {s:.6} mm) the joint interpolation reaches {t} = {a:.6}°, C = {c:.6}°, outside {}",
                    kin.ranges_text("or"),
                    t = kin.kind.tilt_name()
                ),
            });
        }
        let p = kinematics::linear_axes(kin, cl, a, c);
        Ok(Some([p[0], p[1], p[2], a, c]))
    }

    /// Joint positions at increasing arc lengths: a joint program's own
    /// ([`Path::programmed_joints`]), else the IKT chained from the previous
    /// (A, C) `prev`.
    pub(super) fn joints(&self, machine: &Machine, s: &[f64], prev: (f64, f64)) -> Result<Vec<[f64; 5]>> {
        let kin = &machine.kinematics;
        let mut seg = 0;
        if let Some(&s0) = s.first() {
            seg = self.seek(0, s0);
        }
        let (mut pa, mut pc) = prev;
        let mut out = Vec::with_capacity(s.len());
        for (k, &sk) in s.iter().enumerate() {
            seg = self.seek(seg, sk);
            if let Some(q) = self.programmed_joints(machine, seg, sk)? {
                out.push(q);
                continue;
            }
            let q = kinematics::ikt_one(kin, &self.eval(seg, sk), pa, pc, k).map_err(|e| match e {
                OgaError::Unreachable { message, .. } => OgaError::Unreachable {
                    sample: self.row[seg + 1],
                    message: format!("(on the move to this block, s = {sk:.6} mm) {message}"),
                },
                other => other,
            })?;
            pa = q[3];
            pc = q[4];
            out.push(q);
        }
        Ok(out)
    }
}
