//! Tests of the whole stage: reference → actual path → errors, against the
//! thesis' equations and figures, the test-only oracle (`oracle`) and a
//! brute-force cross-check.

mod oracle;

use super::reference::pose_of;
use super::*;
use crate::tool::{add, axpy, cross, dot, norm, scale, sub, unit};

/// CAM direction: reference C_L, u from contact points, normals and feeds.
fn cam(tool: Tool, tilt: f64, yaw: f64, cc: &[V3], n: &[V3], f: &[V3]) -> Vec<f64> {
    let pose = ToolPose::from_degrees(tilt, yaw, &tool).unwrap();
    let mut out = Vec::new();
    for i in 0..cc.len() {
        let u = pose.tool_axis(f[i], n[i]);
        let cl = tool.cl_from_cc(cc[i], u, n[i]).unwrap();
        out.extend_from_slice(&[cl[0], cl[1], cl[2], u[0], u[1], u[2]]);
    }
    out
}

fn line(nk: usize, h: f64) -> (Vec<V3>, Vec<V3>, Vec<V3>) {
    let cc = (0..nk).map(|k| [1.0, 2.0 + h * k as f64, -3.0]).collect();
    (cc, vec![[0.0, 0.0, 1.0]; nk], vec![[0.0, 1.0, 0.0]; nk])
}

/// Circle of radius rho in the x–y plane, n outward (convex part).
fn circle(nk: usize, rho: f64, dphi: f64) -> (Vec<V3>, Vec<V3>, Vec<V3>) {
    let mut cc = vec![];
    let mut n = vec![];
    let mut f = vec![];
    for k in 0..nk {
        let a = dphi * k as f64;
        cc.push([rho * a.cos(), rho * a.sin(), 0.0]);
        n.push([a.cos(), a.sin(), 0.0]);
        f.push([-a.sin(), a.cos(), 0.0]);
    }
    (cc, n, f)
}

#[test]
fn straight_line_offset_eq_1_18_1_21_both_estimators() {
    for est in [Estimator::Exact, Estimator::Thesis] {
        for tool in [Tool::ball(5.0).unwrap(), Tool::toric(6.0, 2.0).unwrap(), Tool::flat(4.0).unwrap()] {
            let (cc, n, f) = line(50, 0.3);
            let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
            for delta in [0.01, -0.02, 0.0] {
                // actual: the same path shifted along n by delta, lagging 3 samples
                let mut act = vec![];
                for k in 0..50 {
                    let j = (k as usize).saturating_sub(3);
                    let row = &r[6 * j..6 * j + 6];
                    act.extend_from_slice(&[row[0], row[1], row[2] + delta, row[3], row[4], row[5]]);
                }
                let opts = ContourOptions { estimator: est, ..Default::default() };
                let res = contour_error_cl(&r, &act, tool, 5.0, 0.0, opts).unwrap();
                for k in 0..50 {
                    assert!((res.eps_c[k] - delta).abs() < 1e-9, "{est:?} {tool:?} k={k}: {} vs {delta}", res.eps_c[k]);
                    assert!((res.eps_l[k] - delta.abs()).abs() < 1e-9);
                }
                // e_t (1.5) of a 3-sample lag: 0.9 mm along the path (plus the offset)
                let et = (0.9f64 * 0.9 + delta * delta).sqrt();
                assert!((res.e_t[20] - et).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn circle_radial_error_eq_1_20_and_1_18() {
    // a tool with a negligible radius and no tilt: C_C = C_L, n = u, so the
    // test checks the polyline geometry exactly
    let tool = Tool::ball(1e-9).unwrap();
    let (rho, dphi, nk) = (20.0, 0.01, 200);
    let (cc, n, f) = circle(nk, rho, dphi);
    let r = cam(tool, 0.0, 0.0, &cc, &n, &f);
    for delta in [0.05, -0.05] {
        let (cca, na, fa) = circle(nk, rho + delta, dphi);
        let a = cam(tool, 0.0, 0.0, &cca, &na, &fa);
        let res = contour_error_cl(&r, &a, tool, 0.0, 0.0, ContourOptions::default()).unwrap();
        // outward: region III, distance to the vertex (1.20), positive (under-cut);
        // inward: perpendicular to a chord (1.18)/(1.19), |δ| cos(Δ/2), negative
        let expect = if delta > 0.0 { delta } else { delta * (dphi / 2.0).cos() };
        for k in 1..nk - 1 {
            assert!((res.eps_c[k] - expect).abs() < 1e-9, "k={k} {} vs {expect}", res.eps_c[k]);
        }
    }
}

#[test]
fn three_regions_of_fig_1_17() {
    // reference polyline C0=(0,0) C1=(10,0) C2=(20,10) in the x-y plane, n = +z
    // (points are given in z to have a sign), small tool: C_C = C_L.
    let tool = Tool::ball(1e-9).unwrap();
    let cc = vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 10.0, 0.0]];
    let up = [0.0, 0.0, 1.0];
    let f = vec![[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5f64.sqrt(), 0.5f64.sqrt(), 0.0]];
    let r = cam(tool, 0.0, 0.0, &cc, &[up; 3], &f);
    let opts = ContourOptions { drop_standstill: true, ..Default::default() };
    let reference = ContourReference::new(&r, tool, 0.0, 0.0, opts).unwrap();
    let eval = |p: V3| {
        let mut st = reference.initial_state(0);
        st.k = 1;
        reference.step(&mut st, p, up)
    };
    // region I, (1.18): above segment C0C1 at x = 4
    let e = eval([4.0, -1.0, 2.0]);
    assert!((e.eps_c - 5f64.sqrt()).abs() < 1e-9 && e.segment == 0);
    // region II, (1.19): beside segment C1C2
    let p = [15.0, 5.0 - 3.0, -1.0];
    let d = [10.0, 10.0, 0.0];
    let w = sub(p, cc[1]);
    let cr = cross(d, w);
    let expect = norm(cr) / norm(d);
    let e = eval(p);
    assert!((e.eps_c.abs() - expect).abs() < 1e-9 && e.segment == 1, "{e:?}");
    assert!(e.eps_c < 0.0); // below the surface: over-cut (1.21)
                            // region III, (1.20): outside the corner, beyond both normal planes at C1
    let p = [11.0, -2.0, 0.5];
    let e = eval(p);
    assert!((e.eps_c - norm(sub(p, cc[1]))).abs() < 1e-9);
    // before the first and after the last reference point: distance to it
    let p = [-3.0, 0.0, 4.0];
    assert!((eval(p).eps_c - 5.0).abs() < 1e-9);
    let p = add(cc[2], [3.0, 3.0, 0.0]);
    assert!((eval(p).eps_c - 18f64.sqrt()).abs() < 1e-9);
}

#[test]
fn following_with_lag_gives_zero_eps_c_fig_1_15() {
    for est in [Estimator::Exact, Estimator::Thesis] {
        let tool = Tool::ball(5.0).unwrap();
        // circle then helix: reference sampled unevenly
        let nk = 400;
        let mut cc = vec![];
        let mut n = vec![];
        let mut f = vec![];
        let mut a = 0.0;
        for k in 0..nk {
            a += 0.004 + 0.002 * ((k as f64) * 0.1).sin();
            let (rho, pitch) = (15.0, 0.8);
            cc.push([rho * a.cos(), rho * a.sin(), pitch * a]);
            n.push([a.cos(), a.sin(), 0.0]);
            f.push(unit([-rho * a.sin(), rho * a.cos(), pitch], 0.0).unwrap());
        }
        let r = cam(tool, 5.0, 10.0, &cc, &n, &f);
        let lag: usize = 7;
        let mut act = vec![];
        for k in 0..nk {
            let j = (k as usize).saturating_sub(lag);
            act.extend_from_slice(&r[6 * j..6 * j + 6]);
        }
        let res = contour_error_cl(&r, &act, tool, 5.0, 10.0, ContourOptions { estimator: est, ..Default::default() })
            .unwrap();
        let max = res.eps_c.iter().fold(0.0f64, |m, e| m.max(e.abs()));
        assert!(max < 1e-9, "{est:?}: max |eps_c| = {max}");
        assert!(res.e_t[200] > 0.1);
    }
}

#[test]
fn batch_equals_metric_bit_for_bit() {
    let tool = Tool::ball(5.0).unwrap();
    let (cc, n, f) = circle(300, 30.0, 0.01);
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    let (cca, na, fa) = circle(300, 30.02, 0.0099);
    let a = cam(tool, 5.0, 0.0, &cca, &na, &fa);
    let reference = ContourReference::new(&r, tool, 5.0, 0.0, ContourOptions::default()).unwrap();
    let full = reference.evaluate(&a).unwrap();
    let (k0, h) = (120, 25);
    let mut st = reference.initial_state(0);
    reference.advance(&mut st, &a[..6 * k0]).unwrap();
    let mut cands = a[6 * k0..6 * (k0 + h)].to_vec();
    // a second candidate: shifted by 1 µm along z
    let mut c2 = cands.clone();
    for row in c2.chunks_exact_mut(6) {
        row[2] += 1e-3;
    }
    cands.extend_from_slice(&c2);
    let mut out = vec![0.0; 2];
    reference.sum_sq_batch(&st, &cands, h, &mut out).unwrap();
    let expect: f64 = full.eps_c[k0..k0 + h].iter().map(|e| e * e).sum();
    assert_eq!(out[0].to_bits(), expect.to_bits());
    assert!(out[1] != out[0]);
}

#[test]
fn bad_input() {
    let tool = Tool::ball(5.0).unwrap();
    let (cc, n, f) = line(10, 0.3);
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    let o = ContourOptions::default();
    let e = contour_error_cl(&r, &r[..54], tool, 5.0, 0.0, o).unwrap_err().to_string();
    assert!(e.contains("act_clu") && e.contains("9"), "{e}");
    let mut bad = r.clone();
    bad[6 * 4 + 1] = f64::NAN;
    let e = contour_error_cl(&bad, &r, tool, 5.0, 0.0, o).unwrap_err().to_string();
    assert!(e.contains("ref_clu") && e.contains("sample 4"), "{e}");
    let e = contour_error_cl(&r, &bad, tool, 5.0, 0.0, o).unwrap_err().to_string();
    assert!(e.contains("act_clu") && e.contains("sample 4"), "{e}");
    let mut dup = r.clone();
    for j in 0..6 {
        dup[6 * 5 + j] = dup[6 * 4 + j];
    }
    let e = contour_error_cl(&dup, &r, tool, 5.0, 0.0, o).unwrap_err().to_string();
    assert!(e.contains("zero-length") && e.contains("sample 5"), "{e}");
    assert!(contour_error_cl(&dup, &r, tool, 5.0, 0.0, ContourOptions { drop_standstill: true, ..o }).is_ok());
    assert!(contour_error_cl(&r, &r, tool, 90.0, 0.0, o).unwrap_err().to_string().contains("tilt_deg"));
    assert!(contour_error_cl(&r, &r, Tool::Toric { big_r: 1.0, r: 2.0 }, 5.0, 0.0, o).is_err());
    assert!(contour_error_cl(&r, &r, Tool::Ball { r: 0.0 }, 5.0, 0.0, o).is_err());
}

#[test]
fn evaluate_in_chunks_equals_the_step_loop_bit_for_bit() {
    // (1.18)–(1.21), (1.5)–(1.8) on a circle of 40 000 samples (three chunks
    // of the two-pass `evaluate`), the actual path 2 µm outside with a lag:
    // every column equals the plain loop over `step`, on 1 and 2 threads.
    let tool = Tool::ball(5.0).unwrap();
    let nk = 40_000;
    let (cc, n, f) = circle(nk, 3000.0, 1e-4);
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    let (cca, na, fa) = circle(nk, 3000.002, 1e-4);
    let mut a = cam(tool, 5.0, 0.0, &cca, &na, &fa);
    a.rotate_right(6 * 3);
    let reference = ContourReference::new(&r, tool, 5.0, 0.0, ContourOptions::default()).unwrap();
    let mut st = reference.initial_state(0);
    let steps: Vec<PointErrors> = a
        .chunks_exact(6)
        .map(|row| {
            let (cl, u) = pose_of(row, 0);
            reference.step(&mut st, cl, u)
        })
        .collect();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let res = pool.install(|| reference.evaluate(&a).unwrap());
        assert_eq!(res.eps_c.len(), nk);
        for (k, p) in steps.iter().enumerate() {
            let same = res.eps_c[k].to_bits() == p.eps_c.to_bits()
                && res.eps_l[k].to_bits() == p.eps_l.to_bits()
                && res.eps_u[k].to_bits() == p.eps_u.to_bits()
                && res.e_t[k].to_bits() == p.e_t.to_bits()
                && res.cc[k] == p.cc
                && res.segment[k] as usize == p.segment;
            assert!(same, "sample {k} on {threads} threads");
        }
        // 2 µm radial error outside a convex arc: under-cut, + (1.21)
        assert!(res.eps_c[1000..].iter().all(|e| (e - 0.002).abs() < 1e-6), "{threads} threads");
    }
    // a bad sample in a later chunk is named, as in one pass
    let mut bad = a.clone();
    bad[6 * 33_333 + 4] = f64::NAN;
    let e = reference.evaluate(&bad).unwrap_err().to_string();
    assert!(e.contains("act_clu") && e.contains("sample 33333"), "{e}");
}

#[test]
fn merged_standstill_gives_the_vertices_of_the_path_without_it() {
    // A path that moves at every sample takes the parallel fast path of the
    // standstill merge; the same path with repeated samples (merged, the
    // sequential merge) must give the same vertices bit for bit: C_L, arc
    // length, tool axes and the contact points (1.9)/(1.16) of both
    // estimators; the repeated samples map to the vertex they repeat.
    let tool = Tool::ball(5.0).unwrap();
    let (mut cc, mut n, mut f) = (vec![], vec![], vec![]);
    for k in 0..3000 {
        let y = 0.3 * k as f64;
        let dz = 0.25 * (y / 4.0).cos();
        let t = unit([0.0, 1.0, dz], 0.0).unwrap();
        cc.push([0.0, y, (y / 4.0).sin()]);
        f.push(t);
        n.push([0.0, -t[2], t[1]]);
    }
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    let dup_at = [0usize, 1000, 2999];
    let mut dup = Vec::new();
    for (k, row) in r.chunks_exact(6).enumerate() {
        dup.extend_from_slice(row);
        if dup_at.contains(&k) {
            dup.extend_from_slice(row);
        }
    }
    for est in [Estimator::Exact, Estimator::Thesis] {
        let opts = ContourOptions { estimator: est, drop_standstill: true, ..Default::default() };
        let a = ContourReference::new(&r, tool, 5.0, 0.0, opts).unwrap();
        let b = ContourReference::new(&dup, tool, 5.0, 0.0, opts).unwrap();
        assert_eq!(a.n_vertices(), 3000);
        assert_eq!(a.vertex_of_sample(), (0..3000).collect::<Vec<u32>>());
        assert_eq!(a.first_sample_of_vertex, (0..3000).collect::<Vec<u32>>());
        let bits = |x: &ContourReference| -> Vec<u64> {
            let mut v: Vec<u64> = Vec::new();
            for p in [x.cc(), x.normals(), x.feeds(), x.tool_axes(), x.cl_line.pts()] {
                v.extend(p.iter().flatten().map(|c| c.to_bits()));
            }
            v.extend(x.s_cl.iter().map(|c| c.to_bits()));
            v
        };
        assert!(bits(&a) == bits(&b), "{est:?}: merged path differs");
        // the arc length: the running sum of the C_L steps
        let pts = a.cl_line.pts();
        let mut acc = 0.0;
        for k in 1..3000 {
            acc += norm(sub(pts[k], pts[k - 1]));
            assert_eq!(a.s_cl[k].to_bits(), acc.to_bits(), "s_cl[{k}]");
        }
        let vs = b.vertex_of_sample();
        assert_eq!(vs.len(), 3003);
        assert_eq!(
            [vs[0], vs[1], vs[2], vs[1000], vs[1001], vs[1002], vs[1003], vs[3001], vs[3002]],
            [0, 0, 1, 999, 1000, 1000, 1001, 2999, 2999]
        );
    }
}

#[test]
fn reference_is_the_same_on_1_and_2_threads() {
    // > 2 chunks of the causal pass (chunk bounds must not depend on the
    // thread count), dense stretches (cubic tangent) between sparse ones
    // (parabola), merged standstill samples; both estimators, bit for bit
    let tool = Tool::ball(5.0).unwrap();
    let (mut cc, mut n, mut f) = (vec![], vec![], vec![]);
    let mut y = 0.0f64;
    for k in 0..45_000 {
        let h = if (k / 3000) % 2 == 0 { 0.3 } else { 0.03 };
        if k % 7919 != 5 {
            y += h;
        }
        let z = 3.0 * (y / 15.0).sin() + (y / 4.0).sin();
        let dz = 0.2 * (y / 15.0).cos() + 0.25 * (y / 4.0).cos();
        let t = unit([0.0, 1.0, dz], 0.0).unwrap();
        cc.push([0.1 * (y / 7.0).sin(), y, z]);
        f.push(t);
        n.push([0.0, -t[2], t[1]]);
    }
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    for est in [Estimator::Exact, Estimator::Thesis] {
        let opts = ContourOptions { estimator: est, drop_standstill: true, ..Default::default() };
        let build = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| ContourReference::new(&r, tool, 5.0, 0.0, opts).unwrap())
        };
        let (a, b) = (build(1), build(2));
        assert!(a.n_vertices() < 45_000 && a.n_vertices() > 2 * 16384);
        let bits = |x: &ContourReference| -> Vec<u64> {
            let mut v: Vec<u64> = Vec::new();
            for p in [x.cc(), x.normals(), x.feeds(), x.tool_axes(), x.cl_line.pts()] {
                v.extend(p.iter().flatten().map(|c| c.to_bits()));
            }
            v.extend(x.s_cl.iter().map(|c| c.to_bits()));
            v
        };
        assert!(bits(&a) == bits(&b), "{est:?}: the reference differs between 1 and 2 threads");
        assert_eq!(a.flags, b.flags);
        assert_eq!(a.vertex_of_sample(), b.vertex_of_sample());
        let act: Vec<f64> = r
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 6 == 2 { v + 0.003 * ((i / 6) as f64 * 0.7).sin() } else { *v })
            .collect();
        let (ea, eb) = (a.evaluate(&act).unwrap(), b.evaluate(&act).unwrap());
        assert!(ea.eps_c.iter().zip(&eb.eps_c).all(|(x, y)| x.to_bits() == y.to_bits()), "{est:?}: eps_c");
    }
}

#[test]
fn brute_force_cross_check() {
    // noisy actual path around a wavy reference: tracked ε_C equals the
    // brute-force distance to the whole polyline
    let tool = Tool::ball(5.0).unwrap();
    let nk: usize = 600;
    let mut cc = vec![];
    let mut n = vec![];
    let mut f = vec![];
    for k in 0..nk {
        let y = 0.2 * k as f64;
        let z = 3.0 * (y / 15.0).sin();
        let dz = 0.2 * (y / 15.0).cos();
        let t = unit([0.0, 1.0, dz], 0.0).unwrap();
        cc.push([0.0, y, z]);
        f.push(t);
        n.push([0.0, -t[2], t[1]]);
    }
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    let mut a = vec![];
    let mut seed = 1u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for k in 0..nk {
        let j = k.saturating_sub(4);
        let row = &r[6 * j..6 * j + 6];
        a.extend_from_slice(&[
            row[0] + 0.01 * rnd(),
            row[1] + 0.01 * rnd(),
            row[2] + 0.01 * rnd(),
            row[3],
            row[4],
            row[5],
        ]);
    }
    let reference = ContourReference::new(&r, tool, 5.0, 0.0, ContourOptions::default()).unwrap();
    let res = reference.evaluate(&a).unwrap();
    let rc = reference.cc();
    let mut worst = 0.0f64;
    for k in 0..nk {
        let p = res.cc[k];
        let mut best = f64::INFINITY;
        for j in 0..rc.len() - 1 {
            let d = sub(rc[j + 1], rc[j]);
            let w = sub(p, rc[j]);
            let lam = (dot(w, d) / dot(d, d)).clamp(0.0, 1.0);
            best = best.min(norm(axpy(w, -lam, d)));
        }
        worst = worst.max((best - res.eps_c[k].abs()).abs());
    }
    assert!(worst < 1e-12, "worst {worst}");
}

#[test]
fn rest_start_contacts_stay_on_the_generated_cc() {
    // A path starting from rest (C_L steps 0.6 µm, 1.7 µm, … up to 0.3 mm,
    // as planned setpoints do) with 10 pm of deterministic noise on C_L:
    // the vertices of the first 0.1 mm have no chord of `min_chord` behind
    // them. Fig 1.20 accuracy of the exact estimator's contact points
    // (1.9)/(1.16): within 0.1 µm of the generated CC points everywhere;
    // and the vertices of the first `min_chord` are no further off than
    // vertex 0 (whose feed comes from the backward pass over long chords).
    // A fixed point over the µm chords there amplified the noise (the
    // frozen oracle fails the second check: vertex 1 is 3–4 times as far
    // off as vertex 0; on freeform_5axis it did not converge at vertices
    // 1–2 and left an 87 µm spike in the C_C polyline).
    let amp = [1e-8, -0.5e-8, 1e-8];
    for (rho, tilt) in [(12.5f64, 5.0), (40.0, 12.0), (1e6, 12.0)] {
        let tool = Tool::ball(5.0).unwrap();
        let pose = ToolPose::from_degrees(tilt, 0.0, &tool).unwrap();
        let mut s = vec![0.0];
        for k in 0..400 {
            let v = (1.15e-3 * (k as f64 + 0.5)).min(0.3);
            s.push(s[k] + v);
        }
        let (mut r, mut truth) = (vec![], vec![]);
        for (k, &si) in s.iter().enumerate() {
            let a = si / rho;
            let p = [rho * a.sin(), rho - rho * a.cos(), 0.0];
            let f = [a.cos(), a.sin(), 0.0];
            let n = [a.sin(), -a.cos(), 0.0]; // away from the centre: convex
            let u = pose.tool_axis(f, n);
            let cl = add(tool.cl_from_cc(p, u, n).unwrap(), scale(amp, (k as f64 * 1.3).sin()));
            r.extend_from_slice(&[cl[0], cl[1], cl[2], u[0], u[1], u[2]]);
            truth.push(p);
        }
        let n_start = s.iter().filter(|&&x| x < DEFAULT_MIN_CHORD).count();
        assert!(n_start > 10, "the start has µm steps");
        let err = |cc: &[V3]| -> Vec<f64> { truth.iter().zip(cc).map(|(p, c)| norm(sub(*c, *p))).collect() };
        let reference = ContourReference::new(&r, tool, tilt, 0.0, ContourOptions::default()).unwrap();
        assert_eq!(reference.n_not_converged(), 0);
        let e = err(reference.cc());
        let worst = e.iter().cloned().fold(0.0, f64::max);
        let start = e[1..n_start].iter().cloned().fold(0.0, f64::max);
        eprintln!(
            "rho {rho} tilt {tilt}: C_C error max {worst:.3e} mm, first 0.1 mm {start:.3e} mm, vertex 0 {:.3e} mm",
            e[0]
        );
        assert!(worst < 1e-4, "rho {rho} tilt {tilt}: C_C {worst:.3e} mm off");
        assert!(start <= e[0], "rho {rho} tilt {tilt}: start vertices {start:.3e} mm off, vertex 0 {:.3e} mm", e[0]);
        let eo = err(oracle::OracleReference::new(&r, tool, tilt, 0.0, ContourOptions::default()).unwrap().cc());
        assert!(
            eo[1..n_start].iter().cloned().fold(0.0, f64::max) > eo[0],
            "the oracle's start is not worse: the check is vacuous"
        );
    }
}

/// A profile like the thesis part in the y–z plane (curvature up to 0.08 mm⁻¹
/// with smooth transitions, straight portions), dense CC points.
pub(crate) fn thesis_like_profile(h: f64) -> (Vec<V3>, Vec<V3>, Vec<V3>, Vec<f64>) {
    // (length, curvature at the end of the piece); curvature ramps smoothly
    let pieces = [
        (15.0, 0.0),
        (6.0, 0.08),
        (8.0, 0.08),
        (6.0, 0.0),
        (10.0, 0.0),
        (6.0, -0.06),
        (8.0, -0.06),
        (6.0, 0.0),
        (15.0, 0.0),
    ];
    let kappa = |s: f64| -> f64 {
        let mut s0 = 0.0;
        let mut k0 = 0.0;
        for &(l, k1) in &pieces {
            if s <= s0 + l {
                let x = (s - s0) / l;
                let w = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
                return k0 + (k1 - k0) * w;
            }
            s0 += l;
            k0 = k1;
        }
        k0
    };
    let total: f64 = pieces.iter().map(|p| p.0).sum();
    let nk = (total / h) as usize;
    let sub_n = 20;
    let dh = h / sub_n as f64;
    let (mut phi, mut y, mut z) = (0.0f64, 0.0f64, 0.0f64);
    let mut cc = vec![];
    let mut n = vec![];
    let mut f = vec![];
    let mut ks = vec![];
    let mut s = 0.0;
    for _ in 0..nk {
        cc.push([0.0, y, z]);
        f.push([0.0, phi.cos(), phi.sin()]);
        n.push([0.0, -phi.sin(), phi.cos()]);
        ks.push(kappa(s));
        for _ in 0..sub_n {
            // RK4 on (phi, y, z)
            let d = |s: f64, p: f64| (kappa(s), p.cos(), p.sin());
            let k1 = d(s, phi);
            let k2 = d(s + dh / 2.0, phi + dh / 2.0 * k1.0);
            let k3 = d(s + dh / 2.0, phi + dh / 2.0 * k2.0);
            let k4 = d(s + dh, phi + dh * k3.0);
            phi += dh / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            y += dh / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            z += dh / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
            s += dh;
        }
    }
    (cc, n, f, ks)
}

#[test]
fn validation_fig_1_20_recovered_tilt() {
    let tool = Tool::ball(5.0).unwrap();
    let (cc, n, f, ks) = thesis_like_profile(0.02);
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    for est in [Estimator::Exact, Estimator::Thesis] {
        let reference =
            ContourReference::new(&r, tool, 5.0, 0.0, ContourOptions { estimator: est, ..Default::default() }).unwrap();
        let (mut tilt_straight, mut tilt_all, mut cc_err) = (0.0f64, 0.0f64, 0.0f64);
        let (mut tmin, mut tmax, mut off) = (90.0f64, 0.0f64, 0.0f64);
        for i in 2..cc.len() {
            let t = ToolPose::recovered_tilt_deg(reference.normals()[i], reference.tool_axes()[i]);
            let dt = (t - 5.0).abs();
            tilt_all = tilt_all.max(dt);
            tmin = tmin.min(t);
            tmax = tmax.max(t);
            if ks[i] == 0.0 && ks[i - 2] == 0.0 {
                tilt_straight = tilt_straight.max(dt);
            }
            let e = sub(reference.cc()[i], cc[i]);
            cc_err = cc_err.max(norm(e));
            off = off.max(dot(e, n[i]).abs());
        }
        eprintln!(
            "{est:?}: |tilt-5| straight {tilt_straight:.3e} deg, everywhere {tilt_all:.3e} deg (range {tmin:.4}..{tmax:.4}); \
             C_C point error {:.4} um, along n {:.4} um",
            cc_err * 1e3,
            off * 1e3
        );
        assert!(tilt_straight < 1e-4);
        if est == Estimator::Exact {
            assert!(tilt_all < 0.05);
            assert!(cc_err < 1e-4);
            assert_eq!(reference.n_not_converged(), 0);
        }
    }
}

#[test]
fn cutter_bound_is_the_distance_to_the_nearest_ball_centre_segment_bit_for_bit() {
    // The bound as its definition reads (module `cutter_bound`): the least
    // point-to-segment distance of the actual ball centre C_L + r·u from the
    // reference ball centres' segments within NEAR = 3 of the ε_L segment,
    // each distance with its own square root, plus the tolerance; and the
    // objective clamps ε_C to it. Against the precomputed segments and the
    // single square root, on a curved path with actual poses off it.
    let tool = Tool::ball(5.0).unwrap();
    let (cc, n, f) = circle(80, 20.0, 0.02);
    let r = cam(tool, 5.0, 0.0, &cc, &n, &f);
    let reference = ContourReference::new(&r, tool, 5.0, 0.0, ContourOptions::default()).unwrap();
    let centre = |v: usize| axpy(reference.cl_line.pts()[v], 5.0, reference.u[v]);
    let seg_dist = |p: V3, a: V3, b: V3| {
        let d = sub(b, a);
        let dd = dot(d, d);
        let lam = if dd > 0.0 { (dot(sub(p, a), d) / dd).clamp(0.0, 1.0) } else { 0.0 };
        norm(sub(p, axpy(a, lam, d)))
    };
    let mut st = reference.initial_state(0);
    let mut clamped = 0;
    let mut skipped = 0;
    for k in 0..80 {
        // offsets of up to ±0.1 mm across and along the path, tilted axes
        let s = (k as f64 * 0.7).sin();
        let (cl, u) = pose_of(&r, k);
        let cl = add(cl, [0.1 * s, -0.05 * s, 0.02 * (k as f64 * 0.3).cos()]);
        let u = unit(add(u, [0.01 * s, 0.0, 0.0]), 1e-12).unwrap();
        let (e, _, _) = reference.step_cc(&mut st, cl, u);
        let seg = st.seg_l as usize;
        let p = axpy(cl, 5.0, u);
        let (lo, hi) = (seg.saturating_sub(3), (seg + 3).min(78));
        let direct = (lo..=hi).map(|j| seg_dist(p, centre(j), centre(j + 1))).fold(f64::INFINITY, f64::min)
            + CUTTER_BOUND_TOLERANCE;
        assert_eq!(reference.cutter_bound(&st, cl, u).unwrap().to_bits(), direct.to_bits(), "k={k}");
        for eps in [e, 0.5 * CUTTER_BOUND_TOLERANCE, -CUTTER_BOUND_TOLERANCE, 2.0 * direct, -2.0 * direct] {
            let want = if eps.abs() > direct { direct.copysign(eps) } else { eps };
            assert_eq!(reference.objective_eps(k, &st, cl, u, eps).to_bits(), want.to_bits(), "k={k} eps={eps}");
            clamped += usize::from(eps.abs() > direct);
            skipped += usize::from(eps.abs() <= CUTTER_BOUND_TOLERANCE);
        }
    }
    assert!(clamped >= 160 && skipped >= 160, "{clamped} clamped, {skipped} within the tolerance");
    // Points whose nearest segment is not the foot segment (shifted along the
    // path by up to 2.5 segment lengths, 1.6 mm each, and off it by 1 µm to
    // 0.5 mm): the scan that skips far segments still finds the least distance.
    let mut not_foot = 0;
    for seg in 3..75 {
        let (cl0, u0) = pose_of(&r, seg);
        let (cl1, _) = pose_of(&r, seg + 1);
        let t = sub(cl1, cl0);
        for along in [-2.5, -1.2, -0.6, 0.0, 0.4, 0.9, 1.7, 2.5] {
            for off in [1e-3, 0.02, 0.5] {
                let cl = add(axpy(cl0, along, t), [off, -0.7 * off, 0.3 * off]);
                let p = axpy(cl, 5.0, u0);
                let (lo, hi) = (seg.saturating_sub(3), (seg + 3).min(78));
                let dists: Vec<f64> = (lo..=hi).map(|j| seg_dist(p, centre(j), centre(j + 1))).collect();
                let direct = dists.iter().copied().fold(f64::INFINITY, f64::min) + CUTTER_BOUND_TOLERANCE;
                let got = reference.cutter_bound_at(seg, cl, u0).unwrap();
                assert_eq!(got.to_bits(), direct.to_bits(), "seg={seg} along={along} off={off}");
                not_foot += usize::from(dists[seg - lo] > dists.iter().copied().fold(f64::INFINITY, f64::min));
            }
        }
    }
    assert!(not_foot > 500, "{not_foot} points nearest to another segment than the foot one");
}
