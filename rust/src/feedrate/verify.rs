//! Step 6 of the plan (module docs of `feedrate`): the (2.30) differences
//! of sampled joint setpoints, the axis utilisation they give, and the
//! verification of a candidate against the limits.

use crate::differences::backward;
use crate::machine::{AxisId, Machine};

use super::bounds::Grid;
use super::AxisUse;

pub(super) fn limits(machine: &Machine) -> [AxisUse; 5] {
    AxisId::ALL.map(|id| {
        let a = machine.axis(id);
        AxisUse { v: a.v_max_internal(), a: a.a_max_internal(), j: a.j_max_internal() }
    })
}

/// Peak |v|, |a|, |j| per axis by (2.30), with the machine at rest before the
/// first and after the last sample when `at_rest`.
pub fn utilisation(q: &[[f64; 5]], te: f64, at_rest: bool) -> [AxisUse; 5] {
    let mut out = [AxisUse::default(); 5];
    differences(q, te, at_rest, |_, ax, v, a, j| {
        let o = &mut out[ax];
        o.v = o.v.max(v.abs());
        o.a = o.a.max(a.abs());
        o.j = o.j.max(j.abs());
    });
    out
}

/// Calls `f(k, axis, v, a, j)` for the (2.30) differences ending at sample k
/// (k may run 3 past the end with `at_rest`; the sequence is padded by rest).
fn differences(q: &[[f64; 5]], te: f64, at_rest: bool, mut f: impl FnMut(usize, usize, f64, f64, f64)) {
    let n = q.len();
    if n == 0 {
        return;
    }
    let pad = if at_rest { 3 } else { 0 };
    let get = |e: usize| -> &[f64; 5] { &q[e.saturating_sub(pad).min(n - 1)] };
    let (i1, i2, i3) = (1.0 / te, 1.0 / (te * te), 1.0 / (te * te * te));
    let total = n + 2 * pad;
    for e in 3..total {
        let (q0, q1, q2, q3) = (get(e), get(e - 1), get(e - 2), get(e - 3));
        let k = e - pad;
        for ax in 0..5 {
            let [d1, d2, d3] = backward([q0[ax], q1[ax], q2[ax], q3[ax]]);
            f(k, ax, d1 * i1, d2 * i2, d3 * i3);
        }
    }
    if !at_rest {
        // first samples: the v (k ≥ 1) and a (k ≥ 2) that exist.
        for k in 1..n.min(3) {
            let (q0, q1, q2) = (&q[k], &q[k - 1], &q[k.saturating_sub(2)]);
            for ax in 0..5 {
                // x_{k−2}, x_{k−3} do not exist yet: only the v and (k ≥ 2) a that do are used
                let [d1, d2, _] = backward([q0[ax], q1[ax], q2[ax], q2[ax]]);
                f(k, ax, d1 * i1, if k >= 2 { d2 * i2 } else { 0.0 }, 0.0);
            }
        }
    }
}

/// Where sampled setpoints exceed a limit: per grid point, the largest
/// ratio (use / limit, 0 where none) of each kind, spread over ±`reach` grid
/// cells around the samples involved, and the worst ratio with its text.
pub(super) struct Violations {
    /// Velocity or tool-tip feed.
    pub(super) v: Vec<f64>,
    pub(super) a: Vec<f64>,
    pub(super) j: Vec<f64>,
    pub(super) worst: (f64, String),
}

impl Violations {
    /// One speed factor per grid point (1 where nothing is violated): a
    /// velocity ratio r asks for 1/r, an acceleration ratio for 1/√r, a jerk
    /// ratio for 1/∛r (with a 0.5 % overshoot, between 0.3 and 0.98).
    pub(super) fn speed_factor(&self) -> Vec<f64> {
        let f = |r: f64, p: f64| if r > 0.0 { (0.995 * r.powf(-1.0 / p)).clamp(0.3, 0.98) } else { 1.0 };
        (0..self.v.len()).map(|i| f(self.v[i], 1.0).min(f(self.a[i], 2.0)).min(f(self.j[i], 3.0))).collect()
    }
}

/// Verification of sampled setpoints by (2.30) against the full limits `lim`
/// (machine at rest before and after) and the tool-tip feed; `names`: the
/// machine's joint names for the diagnostics (X, Y, Z, A or B, C).
#[allow(clippy::too_many_arguments)]
pub(super) fn verify(
    grid: &Grid,
    lim: &[AxisUse; 5],
    names: &[&str; 5],
    te: f64,
    sl: &[f64],
    s: &[f64],
    q: &[[f64; 5]],
    reach: usize,
) -> Violations {
    let h = grid.h;
    let tol = 1.0 + 1e-9;
    let n = grid.n;
    let mut out = Violations { v: vec![0.0; n], a: vec![0.0; n], j: vec![0.0; n], worst: (1.0, String::new()) };
    let mut hit = |k: usize, ratio: f64, kind: usize, what: String| {
        let k = k.min(sl.len() - 1);
        let lo = sl[k.saturating_sub(3)];
        let g0 = ((lo / h).floor() as usize).saturating_sub(reach);
        let g1 = (((sl[k] / h).ceil() as usize) + reach).min(n - 1);
        let map = match kind {
            0 => &mut out.v,
            1 => &mut out.a,
            _ => &mut out.j,
        };
        for x in &mut map[g0.min(g1)..=g1] {
            *x = x.max(ratio);
        }
        if ratio > out.worst.0 {
            out.worst = (ratio, what);
        }
    };
    differences(q, te, true, |k, ax, vv, aa, jj| {
        let l = &lim[ax];
        let name = names[ax];
        if vv.abs() > l.v * tol {
            hit(
                k,
                vv.abs() / l.v,
                0,
                format!("axis {name} velocity {:.6} > {:.6} at s = {:.4} mm", vv.abs(), l.v, s[k.min(s.len() - 1)]),
            );
        }
        if aa.abs() > l.a * tol {
            hit(
                k,
                aa.abs() / l.a,
                1,
                format!("axis {name} acceleration {:.6} > {:.6} at s = {:.4} mm", aa.abs(), l.a, s[k.min(s.len() - 1)]),
            );
        }
        if jj.abs() > l.j * tol {
            hit(
                k,
                jj.abs() / l.j,
                2,
                format!("axis {name} jerk {:.6} > {:.6} at s = {:.4} mm", jj.abs(), l.j, s[k.min(s.len() - 1)]),
            );
        }
    });
    for k in 1..sl.len() {
        let speed = (sl[k] - sl[k - 1]) / te;
        let g = ((sl[k] / h).round() as usize).min(n - 1);
        let gp = ((sl[k - 1] / h).round() as usize).min(n - 1);
        let f = grid.feed[g].min(grid.feed[gp]);
        if speed > f * tol {
            hit(k, speed / f, 0, format!("tool-tip feed {:.6} mm/s > {:.6} at s = {:.4} mm", speed, f, s[k]));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feedrate::{Interpolation, Motion, Path};

    /// The diagnostics name the machine's own joints: a jump of the tilting
    /// axis on the B/C trunnion is a "B" excess, on the A/C Mikron an "A" one.
    #[test]
    fn diagnostics_name_the_machines_tilting_axis() {
        for (m, tilt) in [(Machine::generic_bc_trunnion(), "B"), (Machine::mikron_ucp710(), "A")] {
            let rows = [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 10.0, 0.0, 0.0, 0.0, 1.0]];
            let path =
                Path::new(&m, &rows, &[f64::NAN; 2], &[Motion::Feed; 2], 1.0, Interpolation::Linear, None, false)
                    .unwrap();
            let grid = Grid::new(&m, &path, 0.0, 10.0, (0.0, 0.0), m.machine.te, 0.98).unwrap();
            let sl: Vec<f64> = (0..=100).map(|k| 0.1 * k as f64).collect();
            let mut q: Vec<[f64; 5]> = sl.iter().map(|&s| [0.0, s, 0.0, 0.0, 0.0]).collect();
            for p in &mut q[50..] {
                p[3] = 5.0; // a 5° step of the tilt between two samples
            }
            let names = m.kinematics.kind.axis_names();
            let found = verify(&grid, &limits(&m), &names, m.machine.te, &sl, &sl, &q, 4);
            assert!(found.worst.0 > 1.0);
            assert!(found.worst.1.starts_with(&format!("axis {tilt} ")), "{}", found.worst.1);
        }
    }
}
