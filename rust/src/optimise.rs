//! Whole-trajectory gain-schedule optimisation (beyond the thesis: its
//! Conclusions ask for "other techniques of optimization").
//!
//! Each tuned gain of each axis is a smooth piecewise-constant schedule: knot
//! values held between knot samples, joined by raised-cosine transitions of
//! `transition` samples that start at the knot. The knot values are optimised
//! on the full-trajectory metric (mean |ε_C| (3.4) by default) by a
//! deterministic pattern search: every iteration evaluates, in parallel, each
//! knot of each gain moved by ±step; the best improving move is accepted (ties
//! to the lowest index); when no move improves, the step is halved; stop at
//! `min_step` or the evaluation budget. Moves that leave the admissible range
//! are clipped; moves that break a constraint more than the warm start does
//! (per constraint, the relative rule of ARCHITECTURE.md over the whole
//! trajectory) are rejected.
//!
//! One evaluation re-simulates only the moved axis, and only from its stored
//! state at the first sample the moved knot affects (the earlier samples are
//! unchanged, so the continuation is bit-identical to a full re-simulation);
//! the other axes keep their stored trajectories.

use rayon::prelude::*;

use crate::best_fixed::PathMetric;
use crate::constraints::{admissible, window_utilisation, AxisLimits, Utilisation};
use crate::drive::{AxisDrive, CurrentStats, DriveOptions, DriveState, Gains};
use crate::errors::{OgaError, Result};
use crate::machine::Machine;
use crate::oga::{choose, SearchAxis, Tuned};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimiseConfig {
    /// Knots per gain (≥ 1), placed at equal arc-length intervals.
    pub knots: usize,
    /// Transition length between knot values, samples.
    pub transition: usize,
    /// Initial step as a fraction of the admissible range width.
    pub step: f64,
    /// Stop when the step falls below this fraction of the range width.
    pub min_step: f64,
    /// Maximum number of trajectory evaluations.
    pub max_evaluations: usize,
}

impl Default for OptimiseConfig {
    fn default() -> Self {
        OptimiseConfig { knots: 12, transition: 20, step: 0.1, min_step: 0.002, max_evaluations: 4000 }
    }
}

/// One optimised gain: axis index, which gain (0 = K^P, 1 = K^F, 2 = K^global),
/// its range and knot values.
#[derive(Debug, Clone, PartialEq)]
pub struct KnotGain {
    pub axis: usize,
    pub which: usize,
    pub range: [f64; 2],
    pub values: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OptimiseOutcome {
    pub kp: Vec<Vec<f64>>,
    pub kf: Vec<Vec<f64>>,
    pub kg: Vec<Vec<f64>>,
    pub x: Vec<Vec<f64>>,
    pub knot_samples: Vec<usize>,
    pub gains: Vec<KnotGain>,
    pub initial_metric: f64,
    pub metric: f64,
    pub evaluations: usize,
    pub iterations: usize,
    pub history: Vec<f64>,
}

/// Expands knot values into a per-sample schedule.
pub fn expand(knot_samples: &[usize], values: &[f64], base: &[f64], transition: usize) -> Vec<f64> {
    let n = base.len();
    let mut out = vec![0.0; n];
    let mut prev = base[0];
    let mut next_knot = 0;
    let mut ramp_start = 0usize;
    let mut from = prev;
    let mut to = prev;
    for (k, o) in out.iter_mut().enumerate() {
        if next_knot < knot_samples.len() && k == knot_samples[next_knot] {
            from = prev;
            to = values[next_knot];
            ramp_start = k;
            next_knot += 1;
        }
        let v = if next_knot == 0 {
            base[k]
        } else {
            let t = if transition == 0 { 1.0 } else { ((k - ramp_start) as f64 / transition as f64).min(1.0) };
            from + (to - from) * 0.5 * (1.0 - (std::f64::consts::PI * t).cos())
        };
        *o = v;
        prev = v;
    }
    out
}

struct AxisTrack {
    drive: AxisDrive,
    /// State before computing instant k (states[k].x = x_k).
    states: Vec<DriveState>,
    x: Vec<f64>,
    stats: Vec<CurrentStats>,
}

#[allow(clippy::too_many_arguments)]
fn simulate_from(drive: &AxisDrive, x_ref: &[f64], sched: &[Gains], start: usize, st0: DriveState, states: &mut [DriveState], x: &mut [f64], stats: &mut [CurrentStats]) {
    let n = x_ref.len();
    let mut st = st0;
    for k in start..n - 1 {
        states[k] = st;
        let mut s = CurrentStats::default();
        drive.step(&mut st, x_ref[k], sched[k], &mut s);
        x[k + 1] = st.x;
        stats[k + 1] = s;
    }
    states[n - 1] = st;
}

#[allow(clippy::too_many_arguments)]
pub fn optimise<M: PathMetric>(
    machine: &Machine,
    te: f64,
    x_ref: &[Vec<f64>],
    joints_ref: &[[f64; 5]],
    s: &[f64],
    axes: &[SearchAxis],
    warm: &[Vec<Gains>],
    cfg: OptimiseConfig,
    metric: &M,
    options: DriveOptions,
) -> Result<OptimiseOutcome> {
    let n = joints_ref.len();
    let na = axes.len();
    if na == 0 || x_ref.len() != na || warm.len() != na || warm.iter().any(|w| w.len() != n) || s.len() != n {
        return Err(OgaError::input("optimise", "one setpoint sequence and one warm-start schedule per axis, of the trajectory length"));
    }
    // Written so that NaN steps are rejected too.
    if cfg.knots == 0 || cfg.step.is_nan() || cfg.step <= 0.0 || cfg.min_step.is_nan() || cfg.min_step <= 0.0 {
        return Err(OgaError::input("optimise", "knots must be >= 1 and steps > 0"));
    }
    // Knots at equal arc length, the first after the start.
    let total = s[n - 1] - s[0];
    let knot_samples: Vec<usize> = (0..cfg.knots)
        .map(|i| {
            let target = s[0] + total * i as f64 / cfg.knots as f64;
            s.partition_point(|&v| v < target).min(n - 2)
        })
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut gains: Vec<KnotGain> = Vec::new();
    for (a, ax) in axes.iter().enumerate() {
        let which: &[usize] = match ax.tuned {
            Tuned::None => &[],
            Tuned::Kp => &[0],
            Tuned::Kf => &[1],
            Tuned::Both => &[0, 1],
            Tuned::Global => &[2],
        };
        for &w in which {
            let range = [ax.kp_range, ax.kf_range, ax.kg_range][w];
            let values = knot_samples.iter().map(|&k| pick(warm[a][k], w).clamp(range[0], range[1])).collect();
            gains.push(KnotGain { axis: a, which: w, range, values });
        }
    }
    let base: Vec<[Vec<f64>; 3]> = warm.iter().map(|w| [0, 1, 2].map(|i| w.iter().map(|g| pick(*g, i)).collect())).collect();
    let schedule_of = |a: usize, gains: &[KnotGain]| -> Vec<Gains> {
        let mut seq = base[a].clone();
        for g in gains.iter().filter(|g| g.axis == a) {
            seq[g.which] = expand(&knot_samples, &g.values, &base[a][g.which], cfg.transition);
        }
        (0..n).map(|k| Gains { kp: seq[0][k], kf: seq[1][k], kg: seq[2][k] }).collect()
    };
    // Initial tracks.
    let mut tracks: Vec<AxisTrack> = Vec::with_capacity(na);
    for (a, ax) in axes.iter().enumerate() {
        let drive = AxisDrive::new(machine, ax.axis, te, options)?;
        let mut states = vec![drive.rest_state(x_ref[a][0]); n];
        let mut x = vec![x_ref[a][0]; n];
        let mut stats = vec![CurrentStats::default(); n];
        let st0 = drive.rest_state(x_ref[a][0]);
        simulate_from(&drive, &x_ref[a], &schedule_of(a, &gains), 0, st0, &mut states, &mut x, &mut stats);
        tracks.push(AxisTrack { drive, states, x, stats });
    }
    let limits: Vec<AxisLimits> = axes.iter().map(|ax| AxisLimits::of(machine, ax.axis)).collect();
    let util = |a: usize, x: &[f64], stats: &[CurrentStats]| -> Utilisation { window_utilisation(&limits[a], te, [x[0]; 3], &x[1..], &stats[1..]) };
    let warm_util: Vec<Utilisation> = (0..na).map(|a| util(a, &tracks[a].x, &tracks[a].stats)).collect();
    let joints = |xs: &[&[f64]]| -> Vec<[f64; 5]> {
        (0..n)
            .map(|k| {
                let mut q = joints_ref[k];
                for (a, ax) in axes.iter().enumerate() {
                    q[ax.axis.index()] = xs[a][k];
                }
                q
            })
            .collect()
    };
    let current_metric = |tracks: &[AxisTrack]| metric.metric(&joints(&tracks.iter().map(|t| t.x.as_slice()).collect::<Vec<_>>()));
    let initial_metric = current_metric(&tracks);
    let mut best = initial_metric;
    let mut history = vec![best];
    let mut steps: Vec<f64> = gains.iter().map(|g| cfg.step * (g.range[1] - g.range[0])).collect();
    let mut evaluations = 1usize;
    let mut iterations = 0usize;
    crate::progress::start(cfg.max_evaluations as u64);
    while evaluations < cfg.max_evaluations {
        if crate::progress::cancelled() {
            return Err(OgaError::Cancelled);
        }
        iterations += 1;
        // Candidate moves: (gain index, knot, new value).
        let mut moves: Vec<(usize, usize, f64)> = Vec::new();
        for (gi, g) in gains.iter().enumerate() {
            let w = g.range[1] - g.range[0];
            if steps[gi] < cfg.min_step * w {
                continue;
            }
            for j in 0..g.values.len() {
                for sign in [-1.0, 1.0] {
                    let v = (g.values[j] + sign * steps[gi]).clamp(g.range[0], g.range[1]);
                    if (v - g.values[j]).abs() > 1e-15 {
                        moves.push((gi, j, v));
                    }
                }
            }
        }
        if moves.is_empty() {
            break;
        }
        let budget = cfg.max_evaluations - evaluations;
        moves.truncate(budget);
        let results: Vec<(f64, f64)> = moves
            .par_iter()
            .map(|&(gi, j, v)| {
                let a = gains[gi].axis;
                let mut trial = gains.clone();
                trial[gi].values[j] = v;
                let sched = schedule_of(a, &trial);
                let start = knot_samples[j];
                let t = &tracks[a];
                let mut states = t.states.clone();
                let mut x = t.x.clone();
                let mut stats = t.stats.clone();
                simulate_from(&t.drive, &x_ref[a], &sched, start, t.states[start], &mut states, &mut x, &mut stats);
                if !admissible(&util(a, &x, &stats), &warm_util[a], 1e-9) {
                    return (f64::INFINITY, 0.0);
                }
                let xs: Vec<&[f64]> = (0..na).map(|b| if b == a { x.as_slice() } else { tracks[b].x.as_slice() }).collect();
                (metric.metric(&joints(&xs)), (v - gains[gi].values[j]).abs())
            })
            .collect();
        evaluations += moves.len();
        crate::progress::advance(moves.len() as u64);
        let i = choose(&results, crate::best_fixed::METRIC_ATOL);
        if results[i].0 < best * (1.0 - 1e-12) - crate::best_fixed::METRIC_ATOL {
            let (gi, j, v) = moves[i];
            gains[gi].values[j] = v;
            let a = gains[gi].axis;
            let sched = schedule_of(a, &gains);
            let start = knot_samples[j];
            let t = &mut tracks[a];
            let st0 = t.states[start];
            simulate_from(&t.drive, &x_ref[a], &sched, start, st0, &mut t.states, &mut t.x, &mut t.stats);
            best = results[i].0;
            history.push(best);
        } else {
            let mut any = false;
            for (gi, st) in steps.iter_mut().enumerate() {
                let w = gains[gi].range[1] - gains[gi].range[0];
                if *st >= cfg.min_step * w {
                    *st *= 0.5;
                    any = true;
                }
            }
            if !any {
                break;
            }
        }
    }
    let scheds: Vec<Vec<Gains>> = (0..na).map(|a| schedule_of(a, &gains)).collect();
    Ok(OptimiseOutcome {
        kp: scheds.iter().map(|s| s.iter().map(|g| g.kp).collect()).collect(),
        kf: scheds.iter().map(|s| s.iter().map(|g| g.kf).collect()).collect(),
        kg: scheds.iter().map(|s| s.iter().map(|g| g.kg).collect()).collect(),
        x: tracks.into_iter().map(|t| t.x).collect(),
        knot_samples,
        gains,
        initial_metric,
        metric: best,
        evaluations,
        iterations,
        history,
    })
}

fn pick(g: Gains, which: usize) -> f64 {
    match which {
        0 => g.kp,
        1 => g.kf,
        _ => g.kg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::{simulate_axis, AxisInput, Schedule};
    use crate::machine::AxisId;

    struct Tracking {
        refs: Vec<[f64; 5]>,
    }
    impl PathMetric for Tracking {
        fn metric(&self, q: &[[f64; 5]]) -> f64 {
            q.iter().zip(&self.refs).map(|(p, r)| ((p[1] - r[1]).powi(2) + (p[2] - r[2]).powi(2)).sqrt()).sum::<f64>() / q.len() as f64
        }
    }

    #[test]
    fn expand_holds_and_ramps() {
        let base = vec![1.0; 30];
        let e = expand(&[5, 20], &[2.0, 0.5], &base, 4);
        assert_eq!(&e[..5], &[1.0; 5]);
        assert!((e[9] - 2.0).abs() < 1e-12 && (e[19] - 2.0).abs() < 1e-12);
        assert!((e[29] - 0.5).abs() < 1e-12);
        assert!(e[6] > 1.0 && e[6] < 2.0);
    }

    #[test]
    fn never_worse_than_warm_start_and_matches_full_resimulation() {
        let m = Machine::mikron_ucp710();
        let n = 300;
        let y: Vec<f64> = (0..n).map(|k| 10.0 * (1.0 - (k as f64 * 0.02).cos())).collect();
        let z: Vec<f64> = (0..n).map(|k| 3.0 * (k as f64 * 0.015).sin()).collect();
        let joints: Vec<[f64; 5]> = (0..n).map(|k| [0.0, y[k], z[k], 0.0, 0.0]).collect();
        let s: Vec<f64> = (0..n).map(|k| k as f64 * 0.1).collect();
        let ax = |axis| SearchAxis {
            axis,
            tuned: Tuned::Kf,
            initial: Gains { kp: 1.2, kf: 0.8, kg: 1.0 },
            kp_range: [0.9, 2.7],
            kf_range: [0.0, 1.08],
            kg_range: [0.5, 1.5],
            lambda_p: 0.0,
            lambda_f: 0.0,
        };
        let axes = [ax(AxisId::Y), ax(AxisId::Z)];
        let warm = vec![vec![Gains { kp: 1.2, kf: 0.8, kg: 1.0 }; n]; 2];
        let metric = Tracking { refs: joints.clone() };
        let cfg = OptimiseConfig { knots: 4, transition: 10, step: 0.1, min_step: 0.01, max_evaluations: 300 };
        let x = vec![y, z];
        let out = optimise(&m, 0.006, &x, &joints, &s, &axes, &warm, cfg, &metric, DriveOptions::default()).unwrap();
        assert!(out.metric <= out.initial_metric);
        assert!(out.metric < out.initial_metric * 0.9, "{} vs {}", out.metric, out.initial_metric);
        assert!(out.history.windows(2).all(|w| w[1] <= w[0]));
        // The windowed continuation equals a full re-simulation of the final schedule.
        for a in 0..2 {
            let inp = AxisInput { axis: axes[a].axis, x_ref: &x[a], kp: Schedule::PerSample(&out.kp[a]), kf: Schedule::PerSample(&out.kf[a]), kg: Schedule::PerSample(&out.kg[a]) };
            let full = simulate_axis(&m, 0.006, &inp, DriveOptions::default()).unwrap();
            assert_eq!(full.x, out.x[a]);
            assert!(out.kf[a].iter().all(|&v| (0.0..=1.08).contains(&v)));
        }
        let direct = metric.metric(&(0..n).map(|k| [0.0, out.x[0][k], out.x[1][k], 0.0, 0.0]).collect::<Vec<_>>());
        assert_eq!(direct, out.metric);
    }
}
