//! `tpgp bench step`: latency of one policy step, side by side with a straightforward step.
//!
//! Models are random but valid ([`tpgp_core::testing::random_model`]): the cost of a step
//! depends on the model's sizes, not on whether it was trained. States are training positions
//! and phi plus noise, with the frames moved a little every call (a moving object). Every call
//! is timed on its own with `std::time::Instant`; allocations are counted by the CLI's
//! counting global allocator around the timed calls. `step-far` times states far outside the
//! data, `step-cold` calls (a twentieth as many) after walking a buffer larger than the
//! last-level cache.

use std::time::Instant;

use anyhow::{Context, bail};
use tpgp_core::Pose;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput, Vector3};
use tpgp_core::rollout::{RolloutOptions, Run, drive};
use tpgp_core::testing::{random_frames, random_model, random_training_positions, step_naive};

use tpgp_core::testing::allocations;

/// Arguments of `tpgp bench step`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchStepArgs {
    /// Timed calls of the real-time step per configuration (`step-cold`: a twentieth of them).
    #[arg(long, default_value_t = 20_000)]
    pub calls: usize,
    /// Timed calls of the straightforward (naive) step per configuration.
    #[arg(long, default_value_t = 2_000)]
    pub naive_calls: usize,
    /// Untimed warm-up calls before each timed series.
    #[arg(long, default_value_t = 500)]
    pub warmup: usize,
    /// Seed of the random models and states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Confidence-weighted blending exponent of the benchmarked models (`gains.confidence`;
    /// 1, the default training's, by default; 0 is the paper's blending).
    #[arg(long, default_value_t = 1.0)]
    pub confidence: f64,
}

/// One benchmarked model size.
#[derive(Debug, Clone, Copy)]
struct Config {
    dim: usize,
    frames: usize,
    inducing: usize,
    train_points: usize,
}

const CONFIGS: [Config; 2] = [
    Config { dim: 2, frames: 2, inducing: 100, train_points: 2000 },
    Config { dim: 3, frames: 3, inducing: 200, train_points: 10_000 },
];

/// Distinct states cycled through by the timed calls.
const STATE_POOL: usize = 4096;

/// Steps of the timed rollout, and how many times it is repeated (the median is printed).
const ROLLOUT_STEPS: usize = 1000;
const ROLLOUT_REPEATS: usize = 11;

/// splitmix64: a few lines of deterministic noise without another dependency.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        // Uniform in [-1, 1).
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// States around the training data: a training position and phi plus noise, frames moved a
/// little from the training poses.
fn states(model: &Model, c: Config, seed: u64) -> Vec<(Vector3<f64>, Vec<Pose>, f64)> {
    let base = random_frames(c.dim, c.frames, seed);
    let train = random_training_positions(c.dim, c.train_points, seed);
    let mut noise = Noise(seed ^ 0xbe4c);
    let z = if model.dim == 3 { 1.0 } else { 0.0 };
    (0..STATE_POOL)
        .map(|_| {
            let pick = ((noise.next() + 1.0) * 0.5 * train.len() as f64) as usize;
            let (mut p, phi) = train[pick.min(train.len() - 1)];
            p.x += 0.05 * noise.next();
            p.y += 0.05 * noise.next();
            p.z += 0.05 * z * noise.next();
            let frames = base
                .iter()
                .map(|pose| {
                    let mut moved = *pose;
                    moved.translation.x += 0.02 * noise.next();
                    moved.translation.y += 0.02 * noise.next();
                    moved.translation.z += 0.02 * z * noise.next();
                    moved
                })
                .collect();
            (p, frames, phi + 0.02 * noise.next())
        })
        .collect()
}

fn percentile(sorted: &[u64], q: f64) -> u64 {
    let i = ((sorted.len() as f64 * q) as usize).min(sorted.len().saturating_sub(1));
    sorted.get(i).copied().unwrap_or(0)
}

/// p50, p99 and max of per-call times, and allocations per call rounded up (any allocation
/// at all shows as at least 1).
fn summary(times: &mut [u64], allocs: u64) -> String {
    times.sort_unstable();
    let calls = times.len().max(1) as u64;
    format!(
        "p50_ns={} p99_ns={} max_ns={} allocs_per_step={}",
        percentile(times, 0.5),
        percentile(times, 0.99),
        times.last().copied().unwrap_or(0),
        allocs.div_ceil(calls)
    )
}

/// States outside the data: each pool state moved 10 data extents away in a direction of its
/// own, where every kernel value underflows and the step is the variance term, the attractor and
/// the speed limit.
fn far_states(pool: &[(Vector3<f64>, Vec<Pose>, f64)], dim: usize, seed: u64) -> Vec<State> {
    let centre = pool.iter().map(|s| s.0).sum::<Vector3<f64>>() / pool.len().max(1) as f64;
    let extent = pool.iter().map(|s| (s.0 - centre).norm()).fold(0.0, f64::max).max(1e-9);
    let mut noise = Noise(seed ^ 0xfa2);
    pool.iter()
        .map(|(p, frames, phi)| {
            let z = if dim == 3 { noise.next() } else { 0.0 };
            let dir = Vector3::new(noise.next(), noise.next(), z);
            let dir = dir.try_normalize(1e-9).unwrap_or_else(Vector3::x);
            (p + dir * 10.0 * extent, frames.clone(), *phi)
        })
        .collect()
}

type State = (Vector3<f64>, Vec<Pose>, f64);

/// Bytes walked between the calls of `step-cold`: more than the last-level cache of the
/// machines this runs on, so every call starts from cold caches.
const EVICT_BYTES: usize = 64 << 20;

/// `step-cold` times one call in this many of `--calls`.
const COLD_SHARE: usize = 20;

/// Time `calls` steps over `pool` (after `warmup` untimed ones), running `between` untimed
/// before each timed call; the summary line's fields.
fn time_steps(
    policy: &Policy,
    pool: &[State],
    (calls, warmup): (usize, usize),
    mut between: impl FnMut(),
) -> anyhow::Result<String> {
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut times = vec![0u64; calls];
    for (p, frames, phi) in pool.iter().cycle().take(warmup) {
        policy.step(&mut ws, &StepInput { position: *p, frames, phi: *phi }, &mut out)?;
    }
    let mut failed = None;
    let mut allocs = 0;
    for (t, (p, frames, phi)) in times.iter_mut().zip(pool.iter().cycle()) {
        between();
        let input = StepInput { position: *p, frames, phi: *phi };
        let before = allocations();
        let start = Instant::now();
        let r = policy.step(&mut ws, &input, &mut out);
        *t = start.elapsed().as_nanos() as u64;
        allocs += allocations() - before;
        if let Err(e) = r {
            failed = Some(e);
        }
    }
    if let Some(e) = failed {
        bail!("step failed on a benchmark state: {e}");
    }
    Ok(summary(&mut times, allocs))
}

fn bench_config(args: &BenchStepArgs, c: Config) -> anyhow::Result<()> {
    let seed = args.seed;
    let mut model = random_model(c.dim, c.frames, c.inducing, c.train_points, seed);
    model.gains.confidence = args.confidence;
    let policy = Policy::new(&model).context("--confidence: building the policy")?;
    let pool = states(&model, c, seed);
    let label = format!(
        "dim={} frames={} inducing={} train_points={}",
        c.dim, c.frames, c.inducing, c.train_points
    );
    let sizes = (args.calls, args.warmup);
    println!("step {label} {}", time_steps(&policy, &pool, sizes, || {})?);
    let far = far_states(&pool, c.dim, seed);
    println!("step-far {label} {}", time_steps(&policy, &far, sizes, || {})?);
    let mut evict = vec![0u8; EVICT_BYTES];
    let mut round = 0u8;
    // Walking the buffer costs ~10 ms a call: all `--calls` of them made the bench take 7.5
    // minutes instead of seconds; a twentieth still gives the p99 of 1000 calls by default.
    let cold_calls = (args.calls / COLD_SHARE).max(args.calls.min(100));
    let cold = time_steps(&policy, &pool, (cold_calls, args.warmup), || {
        round = round.wrapping_add(1);
        for line in evict.chunks_mut(64) {
            line[0] = line[0].wrapping_add(round);
        }
        std::hint::black_box(&evict);
    })?;
    println!("step-cold {label} {cold}");

    let mut times = vec![0u64; args.naive_calls];
    for (p, frames, phi) in pool.iter().cycle().take(args.warmup.min(args.naive_calls)) {
        step_naive(&model, &StepInput { position: *p, frames, phi: *phi })?;
    }
    let before = allocations();
    for (t, (p, frames, phi)) in times.iter_mut().zip(pool.iter().cycle()) {
        let input = StepInput { position: *p, frames, phi: *phi };
        let start = Instant::now();
        let r = step_naive(&model, &input);
        *t = start.elapsed().as_nanos() as u64;
        std::hint::black_box(r)?;
    }
    let allocs = allocations() - before;
    println!("step-naive {label} {}", summary(&mut times, allocs));
    Ok(())
}

/// A rollout from the first training sample with the training frames, on a phi grid of twice
/// [`ROLLOUT_STEPS`] steps so that phi does not reach 1 before the cap: every rollout then
/// runs exactly [`ROLLOUT_STEPS`] steps (and one final evaluation). Repeated [`ROLLOUT_REPEATS`] times; `total_us` is the
/// fastest run (a run of milliseconds on a shared machine is nearly always preempted at least
/// once, which per-call percentiles filter out but one total cannot), `median_us` the median.
fn bench_rollout(args: &BenchStepArgs, c: Config) -> anyhow::Result<()> {
    let seed = args.seed;
    let mut model = random_model(c.dim, c.frames, c.inducing, c.train_points, seed);
    model.phi_grid = 2 * ROLLOUT_STEPS + 1;
    model.gains.confidence = args.confidence;
    let policy = Policy::new(&model).context("building the policy of the random model")?;
    let frames = random_frames(c.dim, c.frames, seed);
    let start = random_training_positions(c.dim, c.train_points, seed)
        .first()
        .map(|s| s.0)
        .unwrap_or_else(Vector3::zeros);
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut totals = vec![0u64; ROLLOUT_REPEATS];
    let mut steps = 0;
    let mut checksum = 0.0;
    let mut poses = frames.clone();
    let options = RolloutOptions { max_steps: Some(ROLLOUT_STEPS), ..RolloutOptions::default() };
    let run = Run { start, min_steps: 0, options };
    drive(&policy, (&mut ws, &mut out), &mut poses, |_, _| {}, &run, |_, _, _| {})?;
    let before = allocations();
    for total in totals.iter_mut() {
        let t0 = Instant::now();
        let on_row =
            |_: &Vector3<f64>, _: f64, o: &tpgp_core::policy::StepOutput| checksum += o.phi();
        let s = drive(&policy, (&mut ws, &mut out), &mut poses, |_, _| {}, &run, on_row)?;
        *total = t0.elapsed().as_micros() as u64;
        steps = s.steps;
    }
    let allocs = allocations() - before;
    std::hint::black_box(checksum);
    totals.sort_unstable();
    println!(
        "rollout steps={steps} dim={} frames={} inducing={} train_points={} total_us={} \
         median_us={} allocs={}",
        c.dim,
        c.frames,
        c.inducing,
        c.train_points,
        totals.first().copied().unwrap_or(0),
        percentile(&totals, 0.5),
        allocs
    );
    Ok(())
}

/// The phase gate's path (`StepGains::gate`): random models have no gates (no frame leads at
/// a goal the demonstrations agree on), so a trained via-point model, three_frame from
/// `tpgp_lab::synth` (6 demonstrations, dev seed 1, the allocation test's), with states just
/// short of its first gate at 0 to 49 radii from the goal, so that the gate holds phi or lets
/// it go. Timed with the gate on and, on the same states, off: the held steps run the
/// attractor twice.
fn bench_gate(args: &BenchStepArgs) -> anyhow::Result<()> {
    use tpgp_lab::synth::{Task, generate};
    let set = generate(Task::ThreeFrame, 6, 0, 1).context("the gate's demonstrations")?;
    let config = tpgp_core::train::TrainConfig::default();
    let (mut model, _) = tpgp_core::train::train(&set.train, &set.frame_names, &config)
        .context("training the gate's model")?;
    let policy = Policy::new(&model).context("the gate's policy")?;
    let Some(gate) = policy.gates().first().cloned() else {
        bail!("the trained three_frame model has no phase gate");
    };
    let poses = set.train[0].frames().to_vec();
    let goal = poses[gate.frame].point_to_world(&gate.goal);
    let pool: Vec<State> = (0..STATE_POOL)
        .map(|i| {
            let angle = i as f64 * 0.37;
            let reach = gate.radius * (i % 50) as f64;
            let p = goal + reach * Vector3::new(angle.cos(), angle.sin(), 0.0);
            (p, poses.clone(), gate.phi - 1e-4 * (i % 7) as f64)
        })
        .collect();
    let (mut ws, mut out) = (policy.workspace(), policy.output());
    let mut held = 0;
    for (p, frames, phi) in &pool {
        policy.step(&mut ws, &StepInput { position: *p, frames, phi: *phi }, &mut out)?;
        held += usize::from(out.phi() == gate.phi);
    }
    let label = format!("three_frame (trained, dim=2 frames=3) held={held}/{}", pool.len());
    let sizes = (args.calls, args.warmup);
    println!("step-gate {label} {}", time_steps(&policy, &pool, sizes, || {})?);
    model.gains.gate = 0.0;
    let off = Policy::new(&model).context("the gate's policy without the gate")?;
    println!("step-gate-off {label} {}", time_steps(&off, &pool, sizes, || {})?);
    Ok(())
}

/// Run `tpgp bench step`: `step`, `step-far` (states 10 data extents outside the data),
/// `step-cold` (caches evicted before every call) and `step-naive` lines per configuration,
/// `step-gate` and `step-gate-off` (a trained model at its phase gate), then one `rollout`
/// line for the first configuration.
pub fn run(args: &BenchStepArgs) -> anyhow::Result<()> {
    if args.calls == 0 || args.naive_calls == 0 {
        bail!(
            "--calls and --naive-calls must be at least 1 (got {} and {})",
            args.calls,
            args.naive_calls
        );
    }
    for c in CONFIGS {
        bench_config(args, c)?;
    }
    bench_gate(args)?;
    bench_rollout(args, CONFIGS[0])
}
