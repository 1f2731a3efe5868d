//! A simulated 1 kHz Cartesian controller that calls the policy every tick while a task
//! frame moves.
//!
//! Each tick: read the (simulated) measured position and the current frame poses, step the
//! policy, send `position + displacement` as the attractor of an impedance controller, and
//! sleep to the next millisecond. The robot is modelled as tracking its attractor with a
//! first-order lag. Allocation happens only before the loop.
//!
//! The model is trained first on the synthetic `two_frame` task; the loop then runs on a
//! held-out frame configuration whose second frame (the place target) keeps moving.
//! Run with `cargo run --release -p tpgp-core --example controller`.

use std::time::{Duration, Instant};

use tpgp_core::policy::{Policy, StepInput, Vector3};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, generate};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let set = generate(Task::TwoFrame, 10, 1, 7)?;
    let (model, _) = train(&set.train, &set.frame_names, &TrainConfig::default())?;
    // The controller's period: every rate of the step scales with it, so the skill lasts as
    // long at 1 kHz as the demonstrations did.
    let policy = Policy::with_period(&model, 1e-3)?;
    let mut ws = policy.workspace();
    let mut out = policy.output();

    let held_out = &set.test[0];
    let base = held_out.frames().to_vec();
    let mut poses = base.clone();
    let mut position = held_out.positions()[0];
    let mut phi = 0.0;

    let max_ticks = policy.max_steps();
    let period = Duration::from_millis(1);
    let mut latencies_ns: Vec<u64> = Vec::with_capacity(max_ticks);
    let mut overruns = 0;
    let mut out_of_distribution = 0;
    let start = Instant::now();
    let mut deadline = start;
    for tick in 0..max_ticks {
        // The last frame (the place target) slides and wobbles: the skill must follow it.
        let t = tick as f64 * 1e-3;
        let last = poses.len() - 1;
        poses[last].translation = base[last].translation
            + Vector3::new(0.5 * t, 0.3 * (std::f64::consts::TAU * 0.5 * t).sin(), 0.0);

        let t0 = Instant::now();
        policy.step(&mut ws, &StepInput { position, frames: &poses, phi }, &mut out)?;
        latencies_ns.push(t0.elapsed().as_nanos() as u64);
        // A controller would slow down or stop here; this one counts.
        out_of_distribution += usize::from(out.out_of_distribution());

        // The impedance controller pulls the robot most of the way to the attractor per tick.
        let attractor = position + out.displacement();
        position += 0.8 * (attractor - position);
        phi = out.phi();
        if phi >= 1.0 {
            break;
        }

        deadline += period;
        let now = Instant::now();
        if now < deadline {
            std::thread::sleep(deadline - now);
        } else {
            overruns += 1;
        }
    }
    let wall = start.elapsed();
    let ticks = latencies_ns.len();
    latencies_ns.sort_unstable();
    let pct = |q: f64| latencies_ns[((ticks as f64 * q) as usize).min(ticks - 1)];
    let goal = poses[poses.len() - 1].translation;
    println!(
        "ticks={ticks} wall_ms={} overruns={overruns} step_p50_ns={} step_p99_ns={} step_max_ns={}",
        wall.as_millis(),
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    println!(
        "skill lasted {:.2} s at 1 kHz; the demonstrations {:.2} s (median); \
         {out_of_distribution} ticks out of distribution, last std {:.4}",
        ticks as f64 * 1e-3,
        model.timing.duration(),
        out.std()
    );
    println!(
        "final phi={phi:.3} position=({:.3}, {:.3}) moving goal=({:.3}, {:.3}) distance={:.3}",
        position.x,
        position.y,
        goal.x,
        goal.y,
        (position - goal).norm()
    );
    if let (Some(g), Some(o)) = (out.gripper(), out.orientation()) {
        println!("last command: gripper={g} orientation={o:?}");
    }
    Ok(())
}
