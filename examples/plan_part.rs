//! Plans a bundled CL part with the Rust core only (no Python): prints the
//! sample count, the cycle time against the V/A-only bound and the planning
//! time. Run: cargo run --release --example plan_part -- fixtures/parts/thesis_like_yza.cl [te] [lp|fir]

use std::time::Instant;

use oga_rs::feedrate::{plan, Motion, PlanOptions};
use oga_rs::Machine;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).map(String::as_str).unwrap_or("fixtures/parts/thesis_like_yza.cl");
    let te: f64 = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(0.006);
    let text = std::fs::read_to_string(path).expect("readable CL file");
    // Minimal GOTO/x,y,z[,i,j,k] reader (the full APT reader is python/oga_rs/io).
    let rows: Vec<[f64; 6]> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("GOTO/"))
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().expect("number")).collect();
            if v.len() >= 6 {
                [v[0], v[1], v[2], v[3], v[4], v[5]]
            } else {
                [v[0], v[1], v[2], 0.0, 0.0, 1.0]
            }
        })
        .collect();
    let m = Machine::mikron_ucp710();
    let mut opts = PlanOptions::new(&m, 3.0);
    opts.te = te;
    if let Some(mode) = args.get(3) {
        opts.jerk_lp = mode == "lp";
    }
    let t0 = Instant::now();
    let (sp, rep) = plan(&m, &rows, &vec![3.0; rows.len()], &vec![Motion::Feed; rows.len()], &opts).expect("plan");
    let dt = t0.elapsed().as_secs_f64();
    let _ = sp;
    println!(
        "{path}: {} blocks, {} samples at Te = {te}, cycle {:.4} s, bound {:.4} s, ratio {:.3}, filter {} s, planned in {:.2} s",
        rows.len(), rep.n_samples, rep.cycle_time, rep.lower_bound_time, rep.cycle_time / rep.lower_bound_time, rep.filter_time, dt
    );
    for (a, u) in rep.utilisation.iter().enumerate() {
        println!("  axis {a}: v {:.3} a {:.3} j {:.3}", u.v, u.a, u.j);
    }
}
