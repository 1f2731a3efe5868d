//! Alignment (paper IV-B, appendix A) on synthetic pick-and-place demonstrations whose true
//! arrival times are known.

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::align::{
    AlignConfig, AlignError, Alignment, Warp, align, interpolate, lcss, lcss_points,
    resample_uniform,
};
use tpgp_core::{DemoError, Demonstration, Pose};

/// A synthetic demonstration and when it really arrived at each frame.
struct Synth {
    demo: Demonstration,
    /// Arrival time at the pick frame (0) and the place frame (1).
    arrival: [f64; 2],
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Start somewhere, move (smoothly) to the origin of frame 0, dwell, move to the origin of frame
/// 1, dwell until the end. Frame 2 is a distractor placed at random and never visited. Frame
/// poses, durations, dwells and the sampling rate all vary per demonstration; sample times are
/// jittered. `dim` is 2 (planar poses, z = 0) or 3 (any rotation). With `via`, frame 0 is a
/// via point passed at constant speed, without stopping.
fn synth(rng: &mut ChaCha8Rng, dim: usize, via: bool) -> Synth {
    let z = |rng: &mut ChaCha8Rng, r: f64| if dim == 3 { rng.random_range(-r..r) } else { 0.0 };
    let pose = |rng: &mut ChaCha8Rng| {
        let (x, y, zz) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), z(rng, 1.0));
        if dim == 3 {
            let q = [0; 4].map(|_| rng.random_range(-1.0..1.0));
            Pose::spatial([x, y, zz], q).unwrap()
        } else {
            Pose::planar(x, y, rng.random_range(-PI..PI)).unwrap()
        }
    };
    let frames = vec![pose(rng), pose(rng), pose(rng)];
    let start =
        Vector3::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..-1.5), z(rng, 1.0));
    // Goals a little off the frame origins, as a human would grasp.
    let goal = |f: &Pose, rng: &mut ChaCha8Rng| {
        let off = Vector3::new(rng.random_range(-0.01..0.01), rng.random_range(-0.01..0.01), 0.0);
        let mut g = f.point_to_world(&off);
        if dim == 2 {
            g.z = 0.0;
        }
        g
    };
    let (g0, g1) = (goal(&frames[0], rng), goal(&frames[1], rng));
    let scale = rng.random_range(0.6..1.8);
    // A person takes longer over a longer distance.
    let move0 = scale * (0.8 + 0.8 * (g0 - start).norm()) * rng.random_range(0.8..1.2);
    let mut dwell0 = scale * rng.random_range(0.2..1.5);
    let mut move1 = scale * (0.8 + 0.8 * (g1 - g0).norm()) * rng.random_range(0.8..1.2);
    if via {
        dwell0 = 0.0;
        move1 = move0 * (g1 - g0).norm() / (g0 - start).norm();
    }
    let profile = |u: f64| if via { u.clamp(0.0, 1.0) } else { smoothstep(u) };
    let dwell1 = scale * rng.random_range(0.3..1.0);
    let a0 = move0;
    let a1 = move0 + dwell0 + move1;
    let end = a1 + dwell1;
    let dt = rng.random_range(0.01..0.03);
    let mut times = Vec::new();
    let mut t = 0.0;
    while t < end {
        times.push(t);
        t += dt * rng.random_range(0.7..1.3);
    }
    times.push(end);
    let positions = times
        .iter()
        .map(|&t| {
            let p = if t <= a0 {
                start + (g0 - start) * profile(t / move0)
            } else if t <= a0 + dwell0 {
                g0
            } else {
                g0 + (g1 - g0) * profile((t - a0 - dwell0) / move1)
            };
            let noise = Vector3::new(
                rng.random_range(-1e-3..1e-3),
                rng.random_range(-1e-3..1e-3),
                z(rng, 1e-3),
            );
            p + noise
        })
        .collect();
    Synth { demo: Demonstration::new(dim, times, positions, frames).unwrap(), arrival: [a0, a1] }
}

fn synth_set(seed: u64, n: usize) -> Vec<Synth> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| synth(&mut rng, 2, false)).collect()
}

/// The same demonstration with other frame poses.
fn with_frames(d: &Demonstration, frames: Vec<Pose>) -> Demonstration {
    Demonstration::new(d.dim(), d.times().to_vec(), d.positions().to_vec(), frames).unwrap()
}

/// Largest minus smallest.
fn spread(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - v.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// Phi each warp gives the true arrival at frame `k`.
fn arrival_phis(set: &[Synth], a: &Alignment, k: usize) -> Vec<f64> {
    set.iter().zip(&a.warps).map(|(s, w)| w.phi_at(s.arrival[k])).collect()
}

#[test]
fn lcss_paper_example() {
    let (x, y) = (b"ABHDE", b"ZBCADE");
    let r = lcss(x.len(), y.len(), None, |i, j| x[i] == y[j]);
    assert_eq!(r.length, 3);
    assert_eq!(r.path, vec![(1, 1), (3, 4), (4, 5)]);
}

#[test]
fn lcss_points_uses_distance_threshold() {
    let x: Vec<_> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
    let y: Vec<_> = (0..5).map(|i| Vector3::new(i as f64, 0.3, 0.0)).collect();
    assert_eq!(lcss_points(&x, &y, 0.31, None).length, 5);
    assert_eq!(lcss_points(&x, &y, 0.29, None).length, 0);
}

#[test]
fn resample_and_interpolate_are_linear_and_clamped() {
    let times = [0.0, 1.0, 3.0];
    let values =
        [Vector3::new(0.0, 0.0, 0.0), Vector3::new(2.0, 0.0, 0.0), Vector3::new(2.0, 4.0, 0.0)];
    assert_eq!(interpolate(&times, &values, -1.0), values[0]);
    assert_eq!(interpolate(&times, &values, 9.0), values[2]);
    assert!((interpolate(&times, &values, 0.25) - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
    assert!((interpolate(&times, &values, 2.0) - Vector3::new(2.0, 2.0, 0.0)).norm() < 1e-12);
    let r = resample_uniform(&times, &values, 4);
    assert_eq!(r.len(), 4);
    assert_eq!(r[0], values[0]);
    assert_eq!(r[3], values[2]);
    assert!((r[1] - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
    assert!((r[2] - Vector3::new(2.0, 2.0, 0.0)).norm() < 1e-12);
}

#[test]
fn warp_rejects_bad_knots_and_inverts() {
    assert!(Warp::new(vec![(0.0, 0.0), (0.5, 2.0), (0.4, 3.0), (1.0, 4.0)]).is_err());
    assert!(Warp::new(vec![(0.0, 0.0), (0.5, 2.0), (0.6, 2.0), (1.0, 4.0)]).is_err());
    assert!(Warp::new(vec![(0.1, 0.0), (1.0, 4.0)]).is_err());
    let w = Warp::new(vec![(0.0, 1.0), (0.5, 2.0), (1.0, 5.0)]).unwrap();
    assert_eq!(w.time_at(0.25), 1.5);
    assert_eq!(w.time_at(0.75), 3.5);
    assert_eq!(w.time_at(-1.0), 1.0);
    assert_eq!(w.time_at(2.0), 5.0);
    for phi in [0.0, 0.1, 0.5, 0.77, 1.0] {
        assert!((w.phi_at(w.time_at(phi)) - phi).abs() < 1e-12);
    }
    assert!(w.time_at(f64::NAN).is_nan() && w.phi_at(f64::NAN).is_nan());
    // Serialised as its knots, and checked when read back.
    let json = serde_json::to_string(&w).unwrap();
    assert_eq!(json, "[[0.0,1.0],[0.5,2.0],[1.0,5.0]]");
    assert_eq!(serde_json::from_str::<Warp>(&json).unwrap(), w);
    assert!(serde_json::from_str::<Warp>("[[0.0,1.0],[0.7,3.0],[0.5,4.0],[1.0,5.0]]").is_err());
}

#[test]
fn alignment_finds_arrivals_and_guards_unvisited_frame() {
    let set = synth_set(11, 10);
    let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let config = AlignConfig::default();
    let a = align(&demos, &config).unwrap();
    let n = config.samples;
    assert_eq!(a.samples, n);
    assert_eq!(a.points.len(), 10);
    // The distractor frame is never visited: no point, no knot.
    assert_eq!(a.knot_phi[2], None);
    assert!(a.points.iter().all(|p| p[2].is_none()));
    for k in 0..2 {
        let phi = a.knot_phi[k].expect("visited frame has a knot");
        assert!(phi > 0.0 && phi < 1.0);
    }
    assert!(a.knot_phi[0] < a.knot_phi[1]);
    // The point is where a demo comes within a quarter of the match threshold of its dwell,
    // so with a decelerating approach it is a few samples early; it must not be late.
    let mut mean_err = [0.0; 2];
    for (s, pts) in set.iter().zip(&a.points) {
        let times = s.demo.times();
        let span = times[times.len() - 1] - times[0];
        for k in 0..2 {
            let idx = pts[k].expect("every demo visits frames 0 and 1");
            let truth = s.arrival[k] / span * (n - 1) as f64;
            let err = idx as f64 - truth;
            eprintln!("frame {k}: point {idx}, true arrival {truth:.1} (error {err:+.1})");
            assert!((-7.0..=1.0).contains(&err), "frame {k}: point {idx}, true arrival {truth:.1}");
            mean_err[k] += err / set.len() as f64;
        }
    }
    for e in mean_err {
        assert!((-4.0..=0.0).contains(&e), "mean error {e}");
    }
}

#[test]
fn warps_are_monotone_and_align_arrivals() {
    let set = synth_set(5, 10);
    let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let a = align(&demos, &AlignConfig::default()).unwrap();
    let mut arrival_phi = [Vec::new(), Vec::new()];
    for (s, w) in set.iter().zip(&a.warps) {
        let times = s.demo.times();
        let (t0, t1) = (times[0], times[times.len() - 1]);
        assert_eq!(w.time_at(0.0), t0);
        assert_eq!(w.time_at(1.0), t1);
        assert!(w.knots().windows(2).all(|p| p[1].0 > p[0].0 && p[1].1 > p[0].1));
        let mut last = f64::NEG_INFINITY;
        for i in 0..=200 {
            let t = w.time_at(i as f64 / 200.0);
            assert!(t > last);
            last = t;
        }
        for (phis, &t) in arrival_phi.iter_mut().zip(&s.arrival) {
            phis.push(w.phi_at(t));
        }
    }
    for (k, phis) in arrival_phi.iter().enumerate() {
        let warped = spread(phis);
        // Unwarped (phi = time / duration) the arrivals spread far more.
        let raw: Vec<f64> = set
            .iter()
            .map(|s| {
                let t = s.demo.times();
                s.arrival[k] / t[t.len() - 1]
            })
            .collect();
        let raw_spread = spread(&raw);
        eprintln!("frame {k}: arrival phi spread {warped:.4} (unwarped {raw_spread:.4})");
        assert!(warped < 0.05, "frame {k}: arrival phi spread {warped}");
        assert!(warped < raw_spread / 2.0);
    }
}

#[test]
fn errors_name_the_problem() {
    let set = synth_set(1, 3);
    let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let ok = AlignConfig::default();
    assert_eq!(align(&demos[..1], &ok), Err(AlignError::TooFewDemos { got: 1 }));
    assert!(matches!(
        align(&demos, &AlignConfig { samples: 4, ..ok.clone() }),
        Err(AlignError::BadSamples { got: 4, .. })
    ));
    for (config, field) in [
        (AlignConfig { threshold: f64::NAN, ..ok.clone() }, "threshold"),
        (AlignConfig { threshold: 0.0, ..ok.clone() }, "threshold"),
        (AlignConfig { band: f64::NAN, ..ok.clone() }, "band"),
        (AlignConfig { band: 0.0, ..ok.clone() }, "band"),
        (AlignConfig { min_share: 0.0, ..ok.clone() }, "min_share"),
        (AlignConfig { min_share: 1.5, ..ok.clone() }, "min_share"),
        (AlignConfig { min_share: f64::NAN, ..ok.clone() }, "min_share"),
    ] {
        let err = align(&demos, &config).unwrap_err();
        assert!(matches!(err, AlignError::BadConfig { field: f, .. } if f == field), "{err}");
        assert!(err.to_string().contains(field));
    }
    // Demonstrations that disagree on the frame count.
    let mut odd = demos.clone();
    let d = &demos[1];
    odd[1] =
        Demonstration::new(2, d.times().to_vec(), d.positions().to_vec(), d.frames()[..1].to_vec())
            .unwrap();
    assert!(matches!(
        align(&odd, &ok),
        Err(AlignError::Demo(DemoError::Inconsistent { index: 1, .. }))
    ));
}

#[test]
fn frame_visited_by_few_demos_is_unvisited() {
    // Three of ten demonstrations have frame 2 where they pick (so they do visit it): they
    // match each other, but 2 of 9 partners is below min_share 0.5.
    let set = synth_set(8, 10);
    let demos: Vec<_> = set
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let f = s.demo.frames();
            if i < 3 { with_frames(&s.demo, vec![f[0], f[1], f[0]]) } else { s.demo.clone() }
        })
        .collect();
    let a = align(&demos, &AlignConfig::default()).unwrap();
    assert_eq!(a.knot_phi[2], None);
    assert!(a.points.iter().all(|p| p[2].is_none()));
    assert!(a.knot_phi[0].is_some() && a.knot_phi[1].is_some());
    // With every demonstration picking at frame 2 it is as visited as frame 0.
    let all: Vec<_> = set
        .iter()
        .map(|s| {
            let f = s.demo.frames();
            with_frames(&s.demo, vec![f[0], f[1], f[0]])
        })
        .collect();
    // Arrival knots only (the departure knots of dwells would add their own).
    let b = align(&all, &AlignConfig { departure: false, ..AlignConfig::default() }).unwrap();
    assert_eq!(b.knot_phi[2], b.knot_phi[0]);
    // Two knots at the same phi: each warp keeps one.
    assert!(b.warps.iter().all(|w| w.knots().len() == 4));
}

#[test]
fn out_of_order_demo_drops_a_knot_and_stays_monotone() {
    // Demonstration 0 visits the frames in the other order (its poses are swapped). Unbanded,
    // so LCSS can match its late visit of frame 0 with the others' early one.
    let set = synth_set(4, 10);
    let mut demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let f = demos[0].frames().to_vec();
    demos[0] = with_frames(&demos[0], vec![f[1], f[0], f[2]]);
    // Arrival knots only, so the count below is of those.
    let config = AlignConfig { band: 1.0, departure: false, ..AlignConfig::default() };
    let a = align(&demos, &config).unwrap();
    let (p0, p1) = (a.knot_phi[0].unwrap(), a.knot_phi[1].unwrap());
    assert!(p0 < p1);
    let odd = &a.points[0];
    assert!(odd[0].unwrap() > odd[1].unwrap(), "demo 0 reaches frame 1 first: {odd:?}");
    // Its two knots conflict with the common order: one is dropped.
    assert_eq!(a.warps[0].knots().len(), 3);
    for w in &a.warps {
        assert!(w.knots().windows(2).all(|p| p[1].0 > p[0].0 && p[1].1 > p[0].1));
    }
    // The others are still aligned.
    for k in 0..2 {
        let phis =
            arrival_phis(&set[1..], &Alignment { warps: a.warps[1..].to_vec(), ..a.clone() }, k);
        assert!(spread(&phis) < 0.05, "frame {k}: {phis:?}");
    }
}

#[test]
fn three_dimensional_demonstrations_align() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let set: Vec<_> = (0..8).map(|_| synth(&mut rng, 3, false)).collect();
    let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let a = align(&demos, &AlignConfig::default()).unwrap();
    assert_eq!(a.knot_phi[2], None);
    for k in 0..2 {
        assert!(a.points.iter().all(|p| p[k].is_some()));
        let phis = arrival_phis(&set, &a, k);
        assert!(spread(&phis) < 0.05, "frame {k}: {phis:?}");
    }
}

#[test]
fn via_point_without_dwell_is_aligned() {
    // Frame 0 is passed at constant speed. Over seeds 0..20 most points are within 1.5 samples
    // of the passage, with the odd outlier (up to 14 samples) when another slow sample of the
    // run wins; the warped spread ranged 0.013 to 0.15 against 0.15 to 0.5 unwarped.
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let set: Vec<_> = (0..10).map(|_| synth(&mut rng, 2, true)).collect();
    let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let a = align(&demos, &AlignConfig::default()).unwrap();
    let n = a.samples;
    let mut errors: Vec<f64> = set
        .iter()
        .zip(&a.points)
        .map(|(s, pts)| {
            let t = s.demo.times();
            pts[0].unwrap() as f64 - s.arrival[0] / t[t.len() - 1] * (n - 1) as f64
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    assert!(errors[5].abs() <= 1.5, "median error {errors:?}");
    let raw: Vec<f64> = set
        .iter()
        .map(|s| {
            let t = s.demo.times();
            s.arrival[0] / t[t.len() - 1]
        })
        .collect();
    let warped = spread(&arrival_phis(&set, &a, 0));
    assert!(warped < 0.08 && warped < spread(&raw) / 3.0, "{warped} vs {}", spread(&raw));
}

#[test]
fn large_sets_compare_a_bounded_spread_of_partners() {
    // 103 > MAX_PARTNERS + 1 demonstrations: each meets 100 others, not all 102.
    let set = synth_set(13, 103);
    let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
    let a = align(&demos, &AlignConfig::default()).unwrap();
    assert_eq!(a.knot_phi[2], None);
    for k in 0..2 {
        let found = a.points.iter().filter(|p| p[k].is_some()).count();
        assert!(found >= 100, "frame {k}: {found} points");
        assert!(spread(&arrival_phis(&set, &a, k)) < 0.08);
    }
}

#[test]
fn config_round_trips_and_rejects_unknown_fields() {
    let c =
        AlignConfig { samples: 80, threshold: 0.05, band: 0.4, min_share: 0.6, departure: false };
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<AlignConfig>(&json).unwrap(), c);
    let partial: AlignConfig = serde_json::from_str(r#"{"samples": 120}"#).unwrap();
    assert_eq!(partial, AlignConfig { samples: 120, ..AlignConfig::default() });
    assert!(serde_json::from_str::<AlignConfig>(r#"{"treshold": 0.1}"#).is_err());
}

/// On-CPU time of this thread in seconds (Linux), so a loaded machine does not inflate it.
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? * 1e-9)
}

/// Cost of the whole alignment (no assertion on time): run with
/// `cargo test --release -p tpgp-core --test alignment timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing() {
    for nd in [10, 30, 100, 300] {
        let set = synth_set(21, nd);
        let demos: Vec<_> = set.iter().map(|s| s.demo.clone()).collect();
        for band in [0.3, 1.0] {
            let config = AlignConfig { band, ..AlignConfig::default() };
            let (wall, cpu) = (std::time::Instant::now(), cpu_seconds());
            let reps = if nd <= 10 { 50 } else { 3 };
            for _ in 0..reps {
                let a = align(&demos, &config).unwrap();
                assert!(a.knot_phi[0].is_some());
            }
            let ms = wall.elapsed().as_secs_f64() * 1e3 / reps as f64;
            let cpu_ms = cpu_seconds().zip(cpu).map(|(b, a)| (b - a) * 1e3 / reps as f64);
            eprintln!(
                "{nd} demos x 3 frames, n = 100, band {band}: {ms:.1} ms wall, {cpu_ms:.1?} ms on CPU"
            );
        }
    }
}
