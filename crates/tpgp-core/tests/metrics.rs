//! Metrics against closed forms, brute force and published reference values.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::metrics::{
    MannWhitneyMethod, final_error, frechet, goal_distances, mann_whitney_u, mann_whitney_u_with,
    moving_goal_distances, ordered_success, ordered_success_moving,
};

fn p2(x: f64, y: f64) -> Vector3<f64> {
    Vector3::new(x, y, 0.0)
}

/// Frechet by the textbook recursion (Eiter & Mannila, Table 1), no memo: fine for tiny inputs.
fn frechet_brute(a: &[Vector3<f64>], b: &[Vector3<f64>], i: usize, j: usize) -> f64 {
    let d = (a[i] - b[j]).norm();
    match (i, j) {
        (0, 0) => d,
        (0, _) => frechet_brute(a, b, 0, j - 1).max(d),
        (_, 0) => frechet_brute(a, b, i - 1, 0).max(d),
        _ => {
            let prev = frechet_brute(a, b, i - 1, j)
                .min(frechet_brute(a, b, i - 1, j - 1))
                .min(frechet_brute(a, b, i, j - 1));
            prev.max(d)
        }
    }
}

#[test]
fn frechet_closed_forms() {
    let a: Vec<_> = (0..30).map(|i| p2(i as f64 * 0.3, (i as f64 * 0.2).sin())).collect();
    assert_eq!(frechet(&a, &a), 0.0);
    // Parallel lines sampled alike, offset by d along the normal.
    let d = 1.7;
    let line: Vec<_> = (0..25).map(|i| p2(i as f64, 0.0)).collect();
    let shifted: Vec<_> = line.iter().map(|p| p + Vector3::new(0.0, d, 0.0)).collect();
    assert!((frechet(&line, &shifted) - d).abs() < 1e-12);
    // Symmetric, and a reversed walk pays the full length.
    assert_eq!(frechet(&a, &shifted), frechet(&shifted, &a));
    let reversed: Vec<_> = line.iter().rev().copied().collect();
    assert!((frechet(&line, &reversed) - 24.0).abs() < 1e-12);
    // Single points: plain distance.
    assert!((frechet(&[p2(0.0, 0.0)], &[p2(3.0, 4.0)]) - 5.0).abs() < 1e-15);
}

#[test]
fn frechet_hand_computed_3x3() {
    // Distance table (rows a, columns b):
    //   a0=(0,0): 1,     sqrt17, sqrt20
    //   a1=(2,0): sqrt5, sqrt5,  sqrt8
    //   a2=(4,0): sqrt17, 1,     2
    // Coupling table: c00 = 1, c11 = sqrt5, c21 = sqrt5, c22 = max(2, min(sqrt5, sqrt8, sqrt5)).
    let a = [p2(0.0, 0.0), p2(2.0, 0.0), p2(4.0, 0.0)];
    let b = [p2(0.0, 1.0), p2(4.0, 1.0), p2(4.0, 2.0)];
    assert!((frechet(&a, &b) - 5f64.sqrt()).abs() < 1e-12);
}

#[test]
fn frechet_matches_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..300 {
        let n = rng.random_range(1..=6);
        let m = rng.random_range(1..=6);
        let pt = |rng: &mut ChaCha8Rng| {
            Vector3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.0..1.0),
            )
        };
        let a: Vec<_> = (0..n).map(|_| pt(&mut rng)).collect();
        let b: Vec<_> = (0..m).map(|_| pt(&mut rng)).collect();
        let want = frechet_brute(&a, &b, n - 1, m - 1);
        assert_eq!(frechet(&a, &b), want, "n={n} m={m}");
    }
}

#[test]
fn empty_inputs_never_panic() {
    let a = [p2(1.0, 1.0)];
    assert_eq!(frechet(&[], &a), f64::INFINITY);
    assert_eq!(frechet(&a, &[]), f64::INFINITY);
    assert_eq!(goal_distances(&[], &a), vec![f64::INFINITY]);
    assert!(goal_distances(&a, &[]).is_empty());
    assert_eq!(final_error(&[], &a[0]), f64::INFINITY);
    assert!(!ordered_success(&[], &a, 1.0));
    assert!(!ordered_success(&a, &[], 1.0));
    assert!(!ordered_success(&a, &a, f64::NAN));
    let r = mann_whitney_u(&[], &[1.0]);
    assert!(r.u.is_nan() && r.p_two_sided == 1.0);
    let r = mann_whitney_u(&[1.0, f64::NAN], &[1.0]);
    assert_eq!(r.p_less, 1.0);
    // All values tied: zero variance, no evidence either way.
    let r = mann_whitney_u(&[2.0; 25], &[2.0; 25]);
    assert_eq!((r.u, r.p_less, r.p_greater, r.p_two_sided), (312.5, 1.0, 1.0, 1.0));
}

#[test]
fn goal_distances_and_final_error() {
    let path = [p2(0.0, 0.0), p2(1.0, 0.0), p2(2.0, 0.0), p2(3.0, 0.0)];
    let goals = [p2(3.0, 1.0), p2(0.5, -2.0)];
    let d = goal_distances(&path, &goals);
    assert!((d[0] - 1.0).abs() < 1e-15);
    assert!((d[1] - (0.25f64 + 4.0).sqrt()).abs() < 1e-15);
    assert!((final_error(&path, &p2(3.0, 4.0)) - 4.0).abs() < 1e-15);
}

#[test]
fn ordered_success_is_order_sensitive() {
    // Visits B, then A.
    let a = p2(5.0, 0.0);
    let b = p2(0.0, 5.0);
    let path: Vec<_> = (0..=10)
        .map(|i| p2(0.0, i as f64 * 0.5))
        .chain((0..=10).map(|i| p2(i as f64 * 0.5, 5.0 - i as f64 * 0.5)))
        .collect();
    assert!(ordered_success(&path, &[b, a], 0.1));
    assert!(!ordered_success(&path, &[a, b], 0.1));
    // Both goals touched, so the order-free metric is blind to it.
    assert!(goal_distances(&path, &[a, b]).iter().all(|d| *d < 1e-12));
    // Revisiting: B, A, B succeeds for (A, B) only because of the second visit.
    let mut back = path.clone();
    back.push(p2(2.5, 2.5));
    back.push(b);
    assert!(ordered_success(&back, &[a, b], 0.1));
    // Tolerance boundary is inclusive; a goal met at the same sample as the previous one counts.
    assert!(ordered_success(&path, &[p2(0.0, 5.3), p2(0.0, 5.3)], 0.3 + 1e-12));
    assert!(!ordered_success(&path, &[p2(-0.3, 10.0)], 4.9));
}

#[test]
fn mann_whitney_textbook_separated_samples() {
    // U = 0 is the single most extreme of the C(6,3) = 20 orderings.
    let r = mann_whitney_u(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]);
    assert!(r.exact);
    assert_eq!(r.u, 0.0);
    assert!((r.p_less - 1.0 / 20.0).abs() < 1e-15);
    assert_eq!(r.p_greater, 1.0);
    assert!((r.p_two_sided - 0.1).abs() < 1e-15);
    let s = mann_whitney_u(&[4.0, 5.0, 6.0], &[1.0, 2.0, 3.0]);
    assert_eq!(s.u, 9.0);
    assert!((s.p_greater - 0.05).abs() < 1e-15);
}

#[test]
fn mann_whitney_scipy_documentation_example() {
    // scipy.stats.mannwhitneyu docs (ages of males / females, Conover's example):
    // exact -> statistic 17, pvalue 0.1111111111111111; asymptotic -> 0.11134688653314041.
    let males = [19.0, 22.0, 16.0, 29.0, 24.0];
    let females = [20.0, 11.0, 17.0, 12.0];
    let r = mann_whitney_u(&males, &females);
    assert!(r.exact);
    assert_eq!(r.u, 17.0);
    assert!((r.p_two_sided - 1.0 / 9.0).abs() < 1e-15);
    // P(U >= 17) = P(U <= 3) = (1 + 1 + 2 + 3) / C(9, 4); P(U <= 17) = 1 - P(U >= 18) = 1 - 4/126.
    assert!((r.p_greater - 7.0 / 126.0).abs() < 1e-15);
    assert!((r.p_less - 122.0 / 126.0).abs() < 1e-15);
    let r = mann_whitney_u_with(&males, &females, MannWhitneyMethod::Asymptotic);
    assert!(!r.exact);
    assert!((r.p_two_sided - 0.11134688653314041).abs() < 1e-13);
}

#[test]
fn mann_whitney_ties_use_normal_approximation() {
    // Worked by hand: U = 2.5, mu = 10, tie sum = 24 + 6 + 6 = 36,
    // var = 20/12 (10 - 36/72) = 15.8333; z_less = (17.5 - 10 - 0.5)/sd. Values from
    // Python's math.erfc on that formula.
    let r = mann_whitney_u(&[1.0, 2.0, 2.0, 3.0], &[2.0, 3.0, 4.0, 5.0, 5.0]);
    assert!(!r.exact);
    assert_eq!(r.u, 2.5);
    assert!((r.p_less - 0.03927292547559535).abs() < 1e-13);
    assert!((r.p_greater - 0.9778107863272566).abs() < 1e-13);
    assert!((r.p_two_sided - 0.0785458509511907).abs() < 1e-13);
    // Asking for exact with ties falls back, and says so.
    let e = mann_whitney_u_with(&[1.0, 2.0, 2.0, 3.0], &[2.0, 3.0], MannWhitneyMethod::Exact);
    assert!(!e.exact);
}

/// Every way of splitting the pooled values into groups of n1 and n2, by bitmask.
fn brute_force_p(a: &[f64], b: &[f64]) -> (f64, f64) {
    let pooled: Vec<f64> = a.iter().chain(b).copied().collect();
    let n = pooled.len();
    let u_of = |mask: u32| {
        let (mut u, mut k) = (0.0, 0);
        for i in 0..n {
            if mask & (1 << i) != 0 {
                k += 1;
                for j in 0..n {
                    if mask & (1 << j) == 0 && pooled[i] > pooled[j] {
                        u += 1.0;
                    }
                }
            }
        }
        (u, k)
    };
    let observed = u_of((1 << a.len()) - 1).0;
    let (mut le, mut ge, mut total) = (0.0, 0.0, 0.0);
    for mask in 0u32..(1 << n) {
        let (u, k) = u_of(mask);
        if k != a.len() {
            continue;
        }
        total += 1.0;
        if u <= observed {
            le += 1.0;
        }
        if u >= observed {
            ge += 1.0;
        }
    }
    (le / total, ge / total)
}

#[test]
fn mann_whitney_exact_matches_permutation_enumeration() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..25 {
        let n1 = rng.random_range(1..=7);
        let n2 = rng.random_range(1..=7);
        let shift = rng.random_range(-1.0..1.0);
        let a: Vec<f64> = (0..n1).map(|_| rng.random::<f64>() + shift).collect();
        let b: Vec<f64> = (0..n2).map(|_| rng.random::<f64>()).collect();
        let r = mann_whitney_u(&a, &b);
        assert!(r.exact);
        let (le, ge) = brute_force_p(&a, &b);
        assert!((r.p_less - le).abs() < 1e-14, "{n1} {n2}: {} vs {le}", r.p_less);
        assert!((r.p_greater - ge).abs() < 1e-14);
        assert!((r.p_two_sided - (2.0 * le.min(ge)).min(1.0)).abs() < 1e-14);
    }
}

#[test]
fn mann_whitney_exact_and_normal_agree_for_large_samples() {
    // At n1 = n2 = 20 the normal approximation with continuity correction is within a few
    // thousandths of the exact tail.
    let a: Vec<f64> = (0..20).map(|i| i as f64 * 1.01 + 3.3).collect();
    let b: Vec<f64> = (0..20).map(|i| i as f64 * 0.97).collect();
    let e = mann_whitney_u(&a, &b);
    let n = mann_whitney_u_with(&a, &b, MannWhitneyMethod::Asymptotic);
    assert!(e.exact && !n.exact);
    assert_eq!(e.u, n.u);
    assert!((e.p_greater - n.p_greater).abs() < 5e-3, "{} vs {}", e.p_greater, n.p_greater);
    assert!((e.p_two_sided - n.p_two_sided).abs() < 5e-3);
    // Above the exact limit the approximation is used.
    let big: Vec<f64> = (0..21).map(|i| i as f64).collect();
    assert!(!mann_whitney_u(&big, &b).exact);
}

#[test]
fn moving_goals_are_judged_where_they_are_at_the_time() {
    // A goal sliding along x from (0, 0) to (4, 0), one unit per sample; the path crosses the
    // x axis at (2, 0) at sample 2, exactly when the goal is there.
    let track: Vec<_> = (0..5).map(|i| p2(f64::from(i), 0.0)).collect();
    let path = [p2(0.0, 3.0), p2(1.0, 1.5), p2(2.0, 0.0), p2(3.0, -1.5), p2(4.0, -3.0)];
    assert_eq!(moving_goal_distances(&path, std::slice::from_ref(&track)), vec![0.0]);
    assert!(ordered_success_moving(&path, std::slice::from_ref(&track), 0.1));
    // Judged against where the goal ends (4, 0) the same path misses by 1.8 (at (3, -1.5)),
    // against where it starts (0, 0) by 1.8 too (at (1, 1.5)).
    let static_end = goal_distances(&path, &[p2(4.0, 0.0)])[0];
    assert!((static_end - 3.25f64.sqrt()).abs() < 1e-12);
    assert!(!ordered_success(&path, &[p2(4.0, 0.0)], 0.1));
    assert!(!ordered_success(&path, &[p2(0.0, 0.0)], 0.1));
    // Being where the goal will be, too early, does not count: the path sits at (4, 0) from
    // sample 0, while the goal only gets there at sample 4.
    let early = [p2(4.0, 0.0), p2(4.0, 0.0), p2(4.0, 0.0)];
    assert_eq!(moving_goal_distances(&early, std::slice::from_ref(&track)), vec![2.0]);
    // Order: a static goal at (0, 3) reached at sample 0 and the moving one at sample 2 pass
    // in that order, not the other way round.
    let first = vec![p2(0.0, 3.0); 5];
    assert!(ordered_success_moving(&path, &[first.clone(), track.clone()], 0.1));
    assert!(!ordered_success_moving(&path, &[track.clone(), first], 0.1));
    // A track shorter than the path stops the comparison: the crossing at sample 2 is unseen.
    assert_eq!(
        moving_goal_distances(&path, &[track[..2].to_vec()]),
        vec![(p2(1.0, 1.5) - p2(1.0, 0.0)).norm()]
    );
    assert!(!ordered_success_moving(&[], std::slice::from_ref(&track), 0.1));
    assert!(!ordered_success_moving(&path, &[], 0.1));
    assert!(!ordered_success_moving(&path, &[track], f64::NAN));
}

#[test]
fn moving_metrics_with_goals_at_rest_are_the_static_ones() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..50 {
        let n = rng.random_range(1..30);
        let path: Vec<_> =
            (0..n).map(|_| p2(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))).collect();
        let goals: Vec<_> =
            (0..3).map(|_| p2(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))).collect();
        let tracks: Vec<Vec<_>> = goals.iter().map(|g| vec![*g; n]).collect();
        assert_eq!(moving_goal_distances(&path, &tracks), goal_distances(&path, &goals));
        for tol in [0.5, 1.5, 3.0] {
            assert_eq!(
                ordered_success_moving(&path, &tracks, tol),
                ordered_success(&path, &goals, tol)
            );
        }
    }
}
