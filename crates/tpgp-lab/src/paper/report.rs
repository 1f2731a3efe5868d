//! Rendering `tpgp bench paper`'s results: the Markdown tables with their significance marks,
//! the goals table and results.json.

use std::fmt::Write as _;

use crate::evaluation::{Metric, Outcome, Summary, compare, significantly_lower, summarise};
use crate::synth::{Shift, Task};

use super::suite::{Evaluated, Suite, Variant};
use super::{COMPARED, PaperOptions};

/// Markdown table of `rows` (label, results): per goal, Frechet and success, train and test.
/// A value is bold when it is significantly better (one-sided Mann-Whitney U, p < 0.05) than
/// the value of every other row, as in the paper's tables.
pub(crate) fn metrics_table(rows: &[(String, &Evaluated)], goals: usize) -> String {
    let mut metrics: Vec<(String, Metric)> =
        (0..goals).map(|g| (format!("goal {}", g + 1), Metric::Goal(g))).collect();
    metrics.push(("Fréchet".into(), Metric::Frechet));
    metrics.push(("final error".into(), Metric::FinalError));
    metrics.push(("success".into(), Metric::Failure));
    let mut s = String::from("| |");
    for (name, _) in &metrics {
        let _ = write!(s, " {name} train | {name} test |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---:|".repeat(2 * metrics.len()));
    s.push('\n');
    for (r, (label, ev)) in rows.iter().enumerate() {
        let _ = write!(s, "| {label} |");
        for (_, metric) in &metrics {
            for split in [Split2::Train, Split2::Test] {
                let own = split.of(ev);
                let best = rows.len() > 1
                    && rows.iter().enumerate().all(|(q, (_, other))| {
                        q == r || significantly_lower(own, split.of(other), *metric)
                    });
                let value = match metric {
                    Metric::Failure => format!("{:.0} %", 100.0 * (1.0 - metric.mean(own))),
                    _ => fmt_distance(metric.mean(own)),
                };
                if best {
                    let _ = write!(s, " **{value}** |");
                } else {
                    let _ = write!(s, " {value} |");
                }
            }
        }
        s.push('\n');
    }
    s
}

#[derive(Clone, Copy)]
enum Split2 {
    Train,
    Test,
}

impl Split2 {
    fn of(self, ev: &Evaluated) -> &[Outcome] {
        match self {
            Split2::Train => &ev.train,
            Split2::Test => &ev.test,
        }
    }
}

/// Three significant digits for distances below 10 (tasks range from metres to centimetres).
pub(crate) fn fmt_distance(v: f64) -> String {
    if !v.is_finite() || v.abs() >= 10.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else if v.abs() >= 0.1 {
        format!("{v:.3}")
    } else {
        format!("{v:.4}")
    }
}

pub(crate) fn fmt_summary(s: &Summary) -> String {
    format!("{:.0} % success over {} configurations", 100.0 * s.success_rate, s.configurations)
}

fn summary_json(s: &Summary) -> serde_json::Value {
    serde_json::json!({
        "configurations": s.configurations,
        "success_rate": s.success_rate,
        "goal_distances": s.goal_distances,
        "frechet": s.frechet,
        "final_error": s.final_error,
    })
}

/// The out-of-distribution sets a method was scored on, by shift name.
fn ood_json(ev: &Evaluated) -> serde_json::Value {
    let sets: serde_json::Map<String, serde_json::Value> = Shift::ALL
        .iter()
        .filter_map(|s| ev.ood.get(s).map(|o| (s.name().to_string(), summary_json(&summarise(o)))))
        .collect();
    serde_json::Value::Object(sets)
}

/// Every evaluated (task, method) as JSON, for scripts and tests.
pub(crate) fn results_json(
    suite: &Suite,
    options: &PaperOptions,
    n_test: usize,
    total_s: f64,
) -> String {
    let mut rows: Vec<_> = suite.done.iter().collect();
    rows.sort_by_key(|((task, v), _)| (task.name(), v.label()));
    let results: Vec<_> = rows
        .into_iter()
        .map(|((task, v), ev)| {
            serde_json::json!({
                "task": task.name(),
                "method": v.label(),
                "train": summary_json(&summarise(&ev.train)),
                "test": summary_json(&summarise(&ev.test)),
                "ood": ood_json(ev),
                "train_seconds": ev.train_s,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "commit": options.commit,
        "quick": options.quick,
        "seeds": options.seeds,
        "train_demonstrations": options.train,
        "test_configurations": n_test,
        "seconds": total_s,
        "results": results,
    });
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
}

pub(crate) fn pct(v: f64) -> String {
    format!("{:.0} %", 100.0 * v)
}

/// Where we stand against the evaluation issue's goals, computed from this run.
pub(crate) fn goals_section(suite: &Suite) -> String {
    let mut s = String::from("## Goals\n\n| goal | measured | met |\n|---|---|---|\n");
    let get = |task, v| suite.done.get(&(task, v));
    let mark = |ok: bool| if ok { "yes" } else { "**no**" };
    for task in [Task::TwoFrame, Task::ThreeFrame] {
        let (Some(tp), Some(gm)) = (get(task, Variant::Tpgp), get(task, Variant::TpGmmLqr)) else {
            continue;
        };
        let (a, b) = (summarise(&tp.test), summarise(&gm.test));
        let ratios: Vec<f64> =
            a.goal_distances.iter().zip(&b.goal_distances).map(|(x, y)| x / y).collect();
        let _ = writeln!(
            s,
            "| {}: TPGP held-out goal distances at most half of TPGMM-LQR's | ratio per goal {} | {} |",
            task.name(),
            ratios.iter().map(|r| format!("{r:.2}")).collect::<Vec<_>>().join(", "),
            mark(ratios.iter().all(|r| *r <= 0.5))
        );
        let _ = writeln!(
            s,
            "| {}: TPGP held-out success above TPGMM-LQR's | {} vs {} | {} |",
            task.name(),
            pct(a.success_rate),
            pct(b.success_rate),
            mark(a.success_rate > b.success_rate)
        );
    }
    for task in [Task::PickPlace, Task::TwoFrame] {
        if let Some(ev) = get(task, Variant::Demos(4)) {
            let r = summarise(&ev.test).success_rate;
            let _ = writeln!(
                s,
                "| {}: held-out success with 4 demonstrations at least 70 % | {} | {} |",
                task.name(),
                pct(r),
                mark(r >= 0.7)
            );
        }
    }
    for task in COMPARED {
        let (Some(tp), Some(gm)) = (get(task, Variant::Tpgp), get(task, Variant::TpGmmLqr)) else {
            continue;
        };
        let paper = get(task, suite.resolve(Variant::Paper));
        let ood_rate = |ev: &Evaluated| {
            let all: Vec<Outcome> = ev.ood.values().flatten().cloned().collect();
            summarise(&all).success_rate
        };
        let mut row = |goal: String, a: f64, b: f64| {
            let _ = writeln!(
                s,
                "| {}: {goal} | {} vs {} | {} |",
                task.name(),
                pct(a),
                pct(b),
                mark(a >= b)
            );
        };
        match task {
            Task::TwoFrame | Task::ThreeFrame | Task::TwoFrameIrrelevant => {
                let (a, b) = (summarise(&tp.test).success_rate, summarise(&gm.test).success_rate);
                row("default held-out success at least TPGMM-LQR's".into(), a, b);
                row(
                    "default out-of-distribution success at least TPGMM-LQR's".into(),
                    ood_rate(tp),
                    ood_rate(gm),
                );
            }
            _ => {
                if let Some(p) = paper {
                    let (a, b) =
                        (summarise(&tp.test).success_rate, summarise(&p.test).success_rate);
                    row("default held-out success at least paper-faithful TPGP's".into(), a, b);
                    row(
                        "default out-of-distribution success at least paper-faithful TPGP's".into(),
                        ood_rate(tp),
                        ood_rate(p),
                    );
                }
            }
        }
        if let Some(p) = paper {
            let (a, b) = (summarise(&tp.test).frechet, summarise(&p.test).frechet);
            // The means decide the row; the p-value says whether a gap either way is more
            // than the configurations' spread (one-sided Mann-Whitney U, "default higher").
            let higher = compare(&tp.test, &p.test, Metric::Frechet).p_greater;
            let _ = writeln!(
                s,
                "| {}: default held-out Fréchet no worse than paper-faithful TPGP's | {} vs {} \
                 (default higher: p = {:.2}) | {} |",
                task.name(),
                fmt_distance(a),
                fmt_distance(b),
                higher,
                mark(a <= b)
            );
        }
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evaluated(goal: f64, spread: f64, success: bool) -> Evaluated {
        let outcomes = (0..8)
            .map(|i| Outcome {
                goal_distances: vec![goal + spread * f64::from(i)],
                frechet: 1.0 + 0.01 * f64::from(i),
                success,
                final_error: goal,
            })
            .collect::<Vec<_>>();
        Evaluated { train: outcomes.clone(), test: outcomes, ..Evaluated::default() }
    }

    #[test]
    fn only_a_significantly_better_row_is_bold() {
        let good = evaluated(0.1, 0.01, true);
        let bad = evaluated(5.0, 0.01, false);
        let t = metrics_table(&[("bad".into(), &bad), ("good".into(), &good)], 1);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4, "{t}");
        let (bad_row, good_row) = (lines[2], lines[3]);
        assert!(!bad_row.contains("**"), "{bad_row}");
        // goal 1 (train, test), final error (train, test), success (train, test) are bold;
        // the Frechet values are identical, so neither row is bold there.
        assert_eq!(good_row.matches("**").count(), 2 * 6, "{good_row}");
        assert!(good_row.contains("**100 %**") && bad_row.contains(" 0 % |"), "{t}");
        assert!(good_row.contains("**0.135**"), "mean goal distance 0.1 + 0.035: {good_row}");
        // One row alone is never bold: there is nothing to be better than.
        assert!(!metrics_table(&[("good".into(), &good)], 1).contains("**"));
    }

    #[test]
    fn distances_keep_three_significant_digits() {
        assert_eq!(fmt_distance(12.345), "12.3");
        assert_eq!(fmt_distance(1.2345), "1.23");
        assert_eq!(fmt_distance(0.12345), "0.123");
        assert_eq!(fmt_distance(0.012345), "0.0123");
        assert_eq!(fmt_distance(f64::INFINITY), "inf");
    }
}
