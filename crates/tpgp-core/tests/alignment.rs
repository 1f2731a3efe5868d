//! Alignment (paper IV-B, appendix A) on synthetic pick-and-place demonstrations whose true
//! arrival times are known.

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::align::{
    AlignConfig, AlignError, Warp, align, interpolate, lcss, lcss_points, resample_uniform,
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
/// jittered.
fn synth(rng: &mut ChaCha8Rng) -> Synth {
    let pose = |rng: &mut ChaCha8Rng| {
        Pose::planar(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-PI..PI),
        )
        .unwrap()
    };
    let frames = vec![pose(rng), pose(rng), pose(rng)];
    let start = Vector3::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..-1.5), 0.0);
    // Goals a little off the frame origins, as a human would grasp.
    let goal = |f: &Pose, rng: &mut ChaCha8Rng| {
        f.point_to_world(&Vector3::new(
            rng.random_range(-0.01..0.01),
            rng.random_range(-0.01..0.01),
            0.0,
        ))
    };
    let (g0, g1) = (goal(&frames[0], rng), goal(&frames[1], rng));
    let scale = rng.random_range(0.6..1.8);
    // A person takes longer over a longer distance.
    let move0 = scale * (0.8 + 0.8 * (g0 - start).norm()) * rng.random_range(0.8..1.2);
    let dwell0 = scale * rng.random_range(0.2..1.5);
    let move1 = scale * (0.8 + 0.8 * (g1 - g0).norm()) * rng.random_range(0.8..1.2);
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
                start + (g0 - start) * smoothstep(t / move0)
            } else if t <= a0 + dwell0 {
                g0
            } else {
                g0 + (g1 - g0) * smoothstep((t - a0 - dwell0) / move1)
            };
            p + Vector3::new(rng.random_range(-1e-3..1e-3), rng.random_range(-1e-3..1e-3), 0.0)
        })
        .collect();
    Synth { demo: Demonstration::new(2, times, positions, frames).unwrap(), arrival: [a0, a1] }
}

fn synth_set(seed: u64, n: usize) -> Vec<Synth> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| synth(&mut rng)).collect()
}

#[test]
fn lcss_paper_example() {
    let (x, y) = (b"ABHDE", b"ZBCADE");
    let r = lcss(x.len(), y.len(), None, |i, j| x[i] == y[j]);
    assert_eq!(r.length, 3);
    assert_eq!(r.path, vec![(1, 1), (3, 4), (4, 5)]);
}

#[test]
fn lcss_band_of_n_equals_unbanded_and_paths_are_valid() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..100 {
        let nx = rng.random_range(0..40);
        let ny = rng.random_range(0..40);
        let x: Vec<u8> = (0..nx).map(|_| rng.random_range(0..3)).collect();
        let y: Vec<u8> = (0..ny).map(|_| rng.random_range(0..3)).collect();
        let m = |i: usize, j: usize| x[i] == y[j];
        let full = lcss(nx, ny, None, m);
        assert_eq!(lcss(nx, ny, Some(nx.max(ny)), m), full);
        // Brute force length.
        let mut l = vec![vec![0usize; ny + 1]; nx + 1];
        for i in 1..=nx {
            for j in 1..=ny {
                l[i][j] = if m(i - 1, j - 1) {
                    l[i - 1][j - 1] + 1
                } else {
                    l[i - 1][j].max(l[i][j - 1])
                };
            }
        }
        assert_eq!(full.length, l[nx][ny]);
        // A banded result is a valid common subsequence inside the band, no longer than full.
        let b = rng.random_range(0..10);
        let banded = lcss(nx, ny, Some(b), m);
        assert!(banded.length <= full.length);
        for r in [&full, &banded] {
            assert_eq!(r.path.len(), r.length);
            assert!(r.path.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 < w[1].1));
            assert!(r.path.iter().all(|&(i, j)| m(i, j)));
        }
        for &(i, j) in &banded.path {
            assert!((i as f64 * ny as f64 / nx as f64 - j as f64).abs() <= b as f64 + 1e-9);
        }
    }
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
        for k in 0..2 {
            arrival_phi[k].push(w.phi_at(s.arrival[k]));
        }
    }
    for (k, phis) in arrival_phi.iter().enumerate() {
        let spread = phis.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - phis.iter().cloned().fold(f64::INFINITY, f64::min);
        // Unwarped (phi = time / duration) the arrivals spread far more.
        let raw: Vec<f64> = set
            .iter()
            .map(|s| {
                let t = s.demo.times();
                s.arrival[k] / t[t.len() - 1]
            })
            .collect();
        let raw_spread = raw.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - raw.iter().cloned().fold(f64::INFINITY, f64::min);
        eprintln!("frame {k}: arrival phi spread {spread:.4} (unwarped {raw_spread:.4})");
        assert!(spread < 0.05, "frame {k}: arrival phi spread {spread}");
        assert!(spread < raw_spread / 2.0);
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
