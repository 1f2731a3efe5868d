//! Timed fits and predictions of the sparse GP (local policy) at the sizes training uses.
//!
//! `cargo bench -p tpgp-core --bench gp_fit` prints the median wall time of several fits per
//! size and the per-call latency of `predict_with_grad`.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::gp::{SparseGp, SparseGpConfig};

/// Demonstration-like data: `demos` noisy 2-D curves of `len` samples each, inputs
/// (position, phi), outputs the next displacement.
fn demo_data(demos: usize, len: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for _ in 0..demos {
        let (ox, oy) = (rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3));
        let bend = rng.random_range(0.5..1.5);
        let pos = |phi: f64| {
            let (sx, sy) = (ox * (1.0 - phi), oy * (1.0 - phi));
            [sx + phi + 0.2 * (bend * 3.0 * phi).sin(), sy + 0.5 * phi * phi]
        };
        for i in 0..len {
            let phi = i as f64 / (len - 1) as f64;
            let p = pos(phi);
            let q = pos((i + 1) as f64 / (len - 1) as f64);
            x.extend([p[0], p[1], phi]);
            y.extend([q[0] - p[0] + 1e-4 * rng.random::<f64>(), q[1] - p[1]]);
        }
    }
    (x, y)
}

/// CPU time of this (single-threaded) process in seconds: the machine may be shared, and
/// wall time then measures the neighbours.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    for (demos, len, m, reps) in [(10, 200, 60, 5), (10, 1000, 60, 3)] {
        let (x, y) = demo_data(demos, len, 1);
        let cfg = SparseGpConfig { inducing: m, ..Default::default() };
        let mut times = Vec::new();
        let mut cpu = Vec::new();
        let mut gp = None;
        for _ in 0..reps {
            let (t, c) = (Instant::now(), cpu_seconds());
            gp = Some(SparseGp::fit(&x, &y, 3, 2, &cfg).expect("fit"));
            times.push(t.elapsed().as_secs_f64());
            cpu.push(cpu_seconds() - c);
        }
        let gp = gp.expect("at least one rep");
        println!(
            "fit N={:>5} M={m} max_iter={}: median wall {:.1} ms, cpu {:.1} ms over {reps} \
             (bound/pt {:.3}, noise {:.2e}, ls {:?})",
            demos * len,
            cfg.max_iter,
            1e3 * median(times),
            1e3 * median(cpu),
            gp.bound_per_point,
            gp.noise_var,
            gp.lengthscales
        );
        let mut mean = [0.0; 2];
        let mut grad = [0.0; 3];
        let calls = 200_000;
        let (t, c) = (Instant::now(), cpu_seconds());
        let mut acc = 0.0;
        for i in 0..calls {
            let phi = (i % 1000) as f64 / 1000.0;
            acc += gp.predict_with_grad(&[phi, 0.2 * phi, phi], &mut mean, &mut grad);
        }
        let per = t.elapsed().as_secs_f64() / calls as f64;
        let per_cpu = (cpu_seconds() - c) / calls as f64;
        println!(
            "  predict_with_grad M={m}: wall {:.0} ns/call, cpu {:.0} ns/call (checksum {acc:.3e})",
            per * 1e9,
            per_cpu * 1e9
        );
    }
}
