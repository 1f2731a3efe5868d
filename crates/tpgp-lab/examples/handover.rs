//! Diagnostic: relevance along rollouts on the approach scenes.
//! `handover SEED SCENE [split]`; env CONF (`gains.confidence`), CAP (`gains.confidence_cap`),
//! GATE (`gains.gate`), VFLOOR (`gains.variance_floor`), FADE (`gains.variance_fade`), TRACE (a configuration whose rollout
//! is printed), BIAS (`classifier.bias_var`), UNV (`classifier.unvisited_offset`), PW, LAMBDA_V and
//! switches, as read below.
use tpgp_core::metrics::{goal_distances, ordered_success};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{Split, TrainConfig, train};
use tpgp_lab::approach::{Scene, generate};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = args.first().map_or(1, |s| s.parse().unwrap());
    let scene: Scene = args.get(1).map_or(Scene::Reach, |s| s.parse().unwrap());
    let mut config = TrainConfig::default();
    if args.get(2).is_some_and(|s| s == "disjoint") {
        config.split = Split::Disjoint { classifier_share: 0.5 };
    }
    if let Ok(c) = std::env::var("CONF") {
        config.gains.confidence = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("BIAS") {
        config.classifier.bias_var = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("CAP") {
        config.gains.confidence_cap = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("GATE") {
        config.gains.gate = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("VFLOOR") {
        config.gains.variance_floor = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("FADE") {
        config.gains.variance_fade = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("UNV") {
        config.classifier.unvisited_offset = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("PW") {
        config.classifier.prior_weight = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("LAMBDA_V") {
        config.classifier.lambda_v = c.parse().unwrap();
    }
    if std::env::var("OLD_G").is_ok() {
        config.classifier.variance_change = tpgp_core::classifier::VarianceChange::Demonstration;
    }
    if std::env::var("NO_DEPARTURE").is_ok() {
        config.align.departure = false;
    }
    if std::env::var("POSTERIOR_REFIT").is_ok() {
        config.fold_refit = tpgp_core::train::FoldRefit::Posterior;
    }
    if std::env::var("OLD_DWELL").is_ok() {
        config.dwell_speed_share = 0.2 * 0.35;
    }
    // The bench's counts: 10 demonstrations, 20 held-out configurations.
    let set = generate(scene, 10, 20, seed).unwrap();
    let t = std::time::Instant::now();
    let (model, _) = train(&set.train, &set.frame_names, &config).unwrap();
    eprintln!("trained in {:.1}s", t.elapsed().as_secs_f64());
    let frames = model.frames();
    let verbose = std::env::var("V").is_ok();
    if verbose {
        for g in tpgp_core::policy::Policy::new(&model).unwrap().gates() {
            println!("gate: frame {} phi {:.3} radius {:.4}", g.frame, g.phi, g.radius);
        }
    }
    let mut a = vec![0.0; frames];
    if verbose {
        print!("curve:");
    }
    for k in 0..=40 {
        let phi = k as f64 / 40.0;
        model.classifier.weights(phi, &mut a);
        if verbose {
            print!(
                " {phi:.3}:[{}]",
                a.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(",")
            );
        }
    }
    if verbose {
        println!();
    }
    let (mut okc, mut worst_all, mut early) = (0, vec![0.0f64; frames], 0);

    for (j, d) in set.test.iter().enumerate() {
        let r = rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default()).unwrap();
        let goals = set.world_goals(d.frames());
        let ok = ordered_success(&r.positions, &goals, set.tolerance);
        let dist = goal_distances(&r.positions, &goals);
        if std::env::var("TRACE").is_ok_and(|t| t == j.to_string()) {
            for (i, p) in r.positions.iter().enumerate().step_by(4) {
                let d: Vec<String> =
                    goals.iter().map(|g| format!("{:.1}", (p - g).norm())).collect();
                let k = i.min(r.alpha.len() - 1);
                println!(
                    "  step {i} phi {:.3} to goals [{}] alpha {:.2?}",
                    r.phi[k],
                    d.join(", "),
                    r.alpha[k]
                );
            }
        }
        let mut worst = vec![0.0f64; frames];
        let mut at = vec![0.0; frames];
        for (i, al) in r.alpha.iter().enumerate() {
            for m in 0..frames {
                if al[m] > worst[m] {
                    worst[m] = al[m];
                    at[m] = r.phi[i];
                }
            }
        }
        // Where relevance hands over from frame 0 to frame 1, and how far from goal 0 then.
        let hand = r.alpha.iter().position(|al| al[1] > al[0]).unwrap_or(0);
        let d0 = (r.positions[hand] - goals[0]).norm();
        okc += usize::from(ok);
        // Hand-over before the first goal was reached?
        let reached = r.positions.iter().position(|p| (p - goals[0]).norm() <= set.tolerance);
        let rise = r.alpha.iter().position(|al| al[1] > 0.5);
        if let (Some(rise), r0) = (rise, reached) {
            if r0.is_none_or(|r0| r0 > rise) {
                early += 1;
            }
        }
        for m in 0..frames {
            worst_all[m] = worst_all[m].max(worst[m]);
        }
        if verbose {
            println!(
                "config {j}: ok {ok} dist {:?} max alpha {:?} at phi {:?}; handover at phi {:.2}, {d0:.1} from goal 1",
                dist.iter().map(|v| (v * 10.0).round() / 10.0).collect::<Vec<_>>(),
                worst.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>(),
                at.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>(),
                r.phi[hand]
            );
        }
    }
    let mut curve_max = vec![0.0f64; frames];
    for k in 0..=200 {
        model.classifier.weights(k as f64 / 200.0, &mut a);
        for m in 0..frames {
            curve_max[m] = curve_max[m].max(a[m]);
        }
    }
    println!(
        "seed {seed} success {okc}/{} early handovers {early} rollout max alpha {:?} curve max {:?}",
        set.test.len(),
        worst_all.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>(),
        curve_max.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>()
    );
}
