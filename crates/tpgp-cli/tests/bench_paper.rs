//! `tpgp bench paper --quick`: every section and figure is written, and the reported numbers
//! are what an independent evaluation through the library computes.

mod support;

use support::ok;
use tpgp_core::metrics::ordered_success;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::approach::{self, Scene};
use tpgp_lab::evaluation::{score, score_moving, tpgp_moving};
use tpgp_lab::synth::{Shift, Task, generate, generate_moving};

fn result<'a>(json: &'a serde_json::Value, task: &str, method: &str) -> &'a serde_json::Value {
    json["results"]
        .as_array()
        .expect("results array")
        .iter()
        .find(|r| r["task"] == task && r["method"] == method)
        .unwrap_or_else(|| panic!("no result for {task} / {method}"))
}

#[test]
fn quick_suite_writes_every_table_and_figure_and_reports_what_it_measured() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("docs");
    // A clean git checkout whose docs/ the bench overwrites: the commit it reports is the one
    // it ran at, not "-dirty" from its own output.
    let git = |args: &[&str]| {
        let o = std::process::Command::new("git").current_dir(dir.path()).args(args).output();
        let o = o.expect("git runs");
        assert!(o.status.success(), "git {args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    };
    git(&["init", "-q"]);
    std::fs::create_dir_all(&out).unwrap();
    // Tracked copies of what it writes first (a figure) and last (the tables).
    for name in ["fig6_two_frame.png", "results.json", "results.md"] {
        std::fs::write(out.join(name), "placeholder\n").unwrap();
        git(&["add", &format!("docs/{name}")]);
    }
    git(&["-c", "user.name=t", "-c", "user.email=t@example.com", "commit", "-qm", "placeholder"]);
    let head = git(&["rev-parse", "--short=12", "HEAD"]);
    // Six demonstrations and three held-out configurations per set keep this test to a few
    // minutes on two cores; the sections and the numbers' provenance are what it checks.
    let (n_train, n_test) = (6, 3);
    let args = ["--train", &n_train.to_string(), "--test", &n_test.to_string()];
    let out_arg = out.to_str().unwrap();
    let stdout =
        ok(dir.path(), &[&["bench", "paper", "--quick", "--out", out_arg][..], &args].concat());
    assert!(stdout.contains("results.md"), "{stdout}");
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for heading in [
        "## Table I",
        "## Irrelevant frame",
        "## The classifier's variance term",
        "## Writing task",
        "## Tables IV and V",
        "## Data split",
    ] {
        assert!(md.contains(heading), "results.md lacks {heading}:\n{md}");
    }
    // Every linked figure exists and is a real, non-blank PNG.
    let mut figures = 0;
    for link in md.split("](").skip(1) {
        let name = link.split(')').next().unwrap();
        let bytes = std::fs::read(out.join(name)).unwrap_or_else(|_| panic!("{name} missing"));
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000, "{name}");
        figures += 1;
    }
    assert!(figures >= 5, "{figures} figures linked");

    // The two-frame held-out success rate, recomputed here from the same seed and defaults.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["commit"], head.as_str());
    assert!(md.contains(&format!("at commit `{head}`,")), "{}", md.lines().nth(2).unwrap_or(""));
    assert!(!git(&["status", "--porcelain"]).is_empty(), "the bench did overwrite a tracked file");
    let reported = result(&json, "two_frame", "TPGP")["test"]["success_rate"].as_f64().unwrap();
    let set = generate(Task::TwoFrame, n_train, n_test, 0).unwrap();
    let (model, _) = train(&set.train, &set.frame_names, &TrainConfig::default()).unwrap();
    let reached = set
        .test
        .iter()
        .filter(|d| {
            let traj =
                rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default()).unwrap();
            ordered_success(&traj.positions, &set.world_goals(d.frames()), set.tolerance)
        })
        .count();
    assert_eq!(reported, reached as f64 / n_test as f64);
    // Every out-of-distribution set, the moving one included, is reported for the three
    // methods of the generalisation table.
    for method in ["TPGP", "TPGMM-LQR", "TPGP (paper)"] {
        let ood = &result(&json, "two_frame", method)["ood"];
        for shift in Shift::ALL.iter().filter(|s| s.applies_to(Task::TwoFrame)) {
            assert_eq!(ood[shift.name()]["configurations"], n_test, "{method} {shift}: {ood}");
        }
    }
    assert!(md.contains("| rotated | moving |"), "the tables have a moving column");
    // The two-frame moving-set success of TPGP, recomputed: each tick's poses fed to the policy.
    let reported = result(&json, "two_frame", "TPGP")["ood"]["moving"]["success_rate"].as_f64();
    let moving = generate_moving(Task::TwoFrame, n_test, 0).unwrap();
    let reached = moving
        .iter()
        .filter(|c| {
            let (traj, times) = tpgp_moving(&model, c).unwrap();
            score_moving(&set, c, &traj.positions, &times).success
        })
        .count();
    assert_eq!(reported, Some(reached as f64 / n_test as f64));
    // The Fréchet goal row: decided by the reported means, with the test's p-value beside them.
    let frechet = |m: &str| result(&json, "two_frame", m)["test"]["frechet"].as_f64().unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| two_frame: default held-out Fréchet no worse"))
        .expect("Fréchet goal row");
    let p: f64 = row.split("p = ").nth(1).unwrap().split(')').next().unwrap().parse().unwrap();
    assert!((0.0..=1.0).contains(&p), "{row}");
    let met = frechet("TPGP") <= frechet("TPGP (paper)");
    assert!(row.ends_with(if met { "| yes |" } else { "| **no** |" }), "{row}");
    // Ablations are reported beside the default, not instead of it.
    let no_var = result(&json, "two_frame", "TPGP w/o var. min.");
    assert_eq!(no_var["test"]["configurations"], n_test);
    assert!(md.contains("TPGP w/o var. min."));
    // Each generalisation switch alone is reported too (--quick: two_frame, no tuned row), on
    // the held-out and every out-of-distribution set.
    assert!(md.contains("## Generalisation switches, one at a time"));
    for label in ["TPGP + mean function", "TPGP - attractor feedforward", "TPGP - attractor"] {
        let r = result(&json, "two_frame", label);
        assert_eq!(r["test"]["configurations"], n_test, "{label}");
        assert_eq!(r["ood"]["far"]["configurations"], n_test, "{label}");
        assert!(md.contains(&format!("| two_frame | {label} |")), "{label}");
    }
    // The second generator's reach scene (--quick: the default only), recomputed: held-out
    // success, and the distractor's largest relevance along the held-out rollouts.
    assert!(md.contains("## Data we did not write with `synth`"));
    let set = approach::generate(Scene::Reach, n_train, n_test, 0).unwrap();
    let (model, _) = train(&set.train, &set.frame_names, &TrainConfig::default()).unwrap();
    let (mut reached, mut peak) = (0, 0.0_f64);
    for d in &set.test {
        let traj =
            rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default()).unwrap();
        reached += usize::from(score(&set, d, &traj.positions).success);
        peak = traj.alpha.iter().fold(peak, |p, a| p.max(a[2]));
    }
    let row = md.lines().find(|l| l.starts_with("| approach_reach | TPGP |")).expect("reach row");
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    assert_eq!(cells[3], format!("{:.0} %", 100.0 * reached as f64 / n_test as f64), "{row}");
    assert_eq!(cells[10], format!("{peak:.3}"), "{row}");
}
