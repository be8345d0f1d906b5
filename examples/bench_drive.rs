//! Drive-simulation micro-benchmarks of the Rust core (no Python in the loop):
//! 3 axes x 852 samples at 6 ms with all inner loops, and one axis over a
//! 25-sample horizon from a snapshot (the unit of work of the OGA searches);
//! the same horizon and the same 3 axes one after the other with the velocity
//! step in the plain order of its equations (`drive::plain`), the baseline
//! of the fast loop, timed interleaved in this process.
//! Run: cargo run --release --example bench_drive

use std::time::Instant;

use oga_rs::drive::plain::simulate_positions_plain;
use oga_rs::drive::{simulate_axes, simulate_axis, AxisDrive, AxisInput, CurrentStats, DriveOptions, Gains, Schedule};
use oga_rs::{AxisId, Machine};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let m = Machine::mikron_ucp710();
    let te = m.machine.te;
    let n = 852;
    let refs: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..n).map(|k| (5.0 + i as f64) * ((k as f64) * 0.01 * (i + 1) as f64).sin()).collect())
        .collect();
    let axes = [AxisId::Y, AxisId::Z, AxisId::A];
    let inputs: Vec<AxisInput> = (0..3)
        .map(|i| AxisInput {
            axis: axes[i],
            x_ref: &refs[i],
            kp: Schedule::Const(1.2),
            kf: Schedule::Const(0.9),
            kg: Schedule::Const(1.0),
        })
        .collect();
    let opts = DriveOptions::default();
    let mut times = Vec::new();
    for _ in 0..30 {
        let t0 = Instant::now();
        let r = simulate_axes(&m, te, &inputs, opts).unwrap();
        std::hint::black_box(&r);
        times.push(t0.elapsed().as_secs_f64());
    }
    println!("full_3axes_852_ms {:.3}", median(times) * 1e3);

    let drive = AxisDrive::new(&m, AxisId::Y, te, opts).unwrap();
    let mut st = drive.rest_state(refs[0][0]);
    let mut stats = CurrentStats::default();
    for &x in &refs[0][..400] {
        drive.step(&mut st, x, Gains { kp: 1.2, kf: 0.9, kg: 1.0 }, &mut stats);
    }
    let snap = st;
    let gains = vec![Gains { kp: 1.3, kf: 0.95, kg: 1.0 }; 25];
    let mut pos = vec![0.0; 25];
    let mut cs = vec![CurrentStats::default(); 25];
    let reps = 2000;
    let mut times = Vec::new();
    for _ in 0..7 {
        let t0 = Instant::now();
        for _ in 0..reps {
            let mut s = snap;
            drive.run_horizon(&mut s, &refs[0][400..425], &gains, &mut pos, &mut cs);
            std::hint::black_box(&pos);
        }
        times.push(t0.elapsed().as_secs_f64() / reps as f64);
    }
    println!("horizon_1axis_25_us {:.2}", median(times) * 1e6);

    // Fast loop against the plain order: alternate the two, best of rounds
    // (the machine is shared; interleaving cancels its drift).
    let (mut fast_h, mut plain_h, mut fast_s, mut plain_s) = (vec![], vec![], vec![], vec![]);
    for _ in 0..9 {
        let t0 = Instant::now();
        for _ in 0..reps {
            let mut s = snap;
            drive.run_horizon(&mut s, &refs[0][400..425], &gains, &mut pos, &mut cs);
            std::hint::black_box(&pos);
        }
        fast_h.push(t0.elapsed().as_secs_f64() / reps as f64);
        let t0 = Instant::now();
        for _ in 0..reps {
            let mut s = snap;
            for k in 0..25 {
                let mut st = CurrentStats::default();
                drive.step_plain(&mut s, refs[0][400 + k], gains[k], &mut st);
                pos[k] = s.x;
                cs[k] = st;
            }
            std::hint::black_box(&pos);
        }
        plain_h.push(t0.elapsed().as_secs_f64() / reps as f64);
        let t0 = Instant::now();
        for inp in &inputs {
            std::hint::black_box(simulate_axis(&m, te, inp, opts).unwrap());
        }
        fast_s.push(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        for inp in &inputs {
            std::hint::black_box(simulate_positions_plain(&m, te, inp, opts).unwrap());
        }
        plain_s.push(t0.elapsed().as_secs_f64());
    }
    let best = |v: &Vec<f64>| v.iter().cloned().fold(f64::INFINITY, f64::min);
    println!("horizon_fast_us {:.2}", best(&fast_h) * 1e6);
    println!("horizon_plain_us {:.2}", best(&plain_h) * 1e6);
    println!("sequential_3axes_fast_ms {:.3}", best(&fast_s) * 1e3);
    println!("sequential_3axes_plain_ms {:.3}", best(&plain_s) * 1e3);
}
