//! The experiments of `tpgp bench paper`, one function each, in the order of results.md. Each
//! trains what it needs through the [`Suite`] (which trains every method once), appends its
//! Markdown section and describes its figures.

use std::fmt::Write as _;

use crate::evaluation::{Metric, TPGMM_REPLANS, significantly_lower, summarise};
use crate::synth::{self, Shift, Task, generate_moving, generate_shifted};

use super::COMPARED;
use super::PaperError;
use super::figure::{
    ABLATION_GREY, BASELINE_ORANGE, Figure, Pick, contrast_index, paths_figure, relevance_figure,
    train_test_panels,
};
use super::report::{fmt_distance, fmt_summary, metrics_table, pct};
use super::sources::{ExternalSet, data_we_did_not_write};
use super::suite::{Evaluated, Suite, Switch, Variant, within};

/// What the experiments share: the suite, the run's size, and the output so far.
pub(crate) struct Run {
    pub(crate) suite: Suite,
    /// Reduced run (`--quick`).
    pub(crate) quick: bool,
    /// results.md below its header.
    pub(crate) md: String,
    pub(crate) figures: Vec<Figure>,
    /// Sets from outside the generators ([`PaperOptions::external`]).
    pub(crate) external: Vec<ExternalSet>,
}

impl Run {
    fn seed0(&self) -> u64 {
        self.suite.seeds.first().copied().unwrap_or(0)
    }
}

/// An experiment: its name in the timing line, and what it runs.
pub(crate) type Experiment = (&'static str, fn(&mut Run) -> Result<(), PaperError>);

/// Every experiment, in the order of results.md.
pub(crate) const ALL: [Experiment; 10] = [
    ("Table I", variance_minimisation),
    ("Tables II, III, writing, pick-and-place", baseline_comparison),
    ("irrelevant frame", irrelevant_frame),
    ("Fig. 10", classifier_variance_term),
    ("Tables IV, V", demonstration_counts),
    ("split", data_split),
    ("out of distribution", out_of_distribution),
    ("generalisation", generalisation),
    ("switches", switches),
    ("data we did not write", data_we_did_not_write),
];

/// Fig. 6 and Table I: variance minimisation on the two-frame task.
fn variance_minimisation(run: &mut Run) -> Result<(), PaperError> {
    let seed0 = run.seed0();
    let task = Task::TwoFrame;
    let set0 = run.suite.set(task, seed0)?.clone();
    run.suite.get(task, Variant::Tpgp)?;
    run.suite.get(task, Variant::NoVarMin)?;
    let done = &run.suite.done;
    let (tp, nv) = (&done[&(task, Variant::Tpgp)], &done[&(task, Variant::NoVarMin)]);
    let md = &mut run.md;
    *md += "## Two-frame task (Fig. 6)\n\n";
    let _ = writeln!(
        md,
        "TPGP: training {}; held-out {}.\n",
        fmt_summary(&summarise(&tp.train)),
        fmt_summary(&summarise(&tp.test))
    );
    let panels = train_test_panels(&set0, 0);
    run.figures.push(paths_figure(
        "fig6_two_frame.png",
        "Two-frame task: TPGP",
        &set0.frame_names,
        &panels,
        tp,
        &[],
    ));
    *md += "![Fig. 6](fig6_two_frame.png)\n\n";
    *md += "## Table I: with and without variance minimisation (two-frame task)\n\n";
    *md += &metrics_table(&[(Variant::NoVarMin.label(), nv), (Variant::Tpgp.label(), tp)], 2);
    let k = contrast_index(tp, nv, set0.test.len());
    let panels = train_test_panels(&set0, k);
    let others = [(Variant::NoVarMin.label(), ABLATION_GREY, nv)];
    run.figures.push(paths_figure(
        "fig9_var_min.png",
        "TPGP with (coloured) and without (dashed) variance minimisation",
        &set0.frame_names,
        &panels,
        tp,
        &others,
    ));
    let _ = writeln!(
        md,
        "\n![Fig. 9](fig9_var_min.png)\n\nHeld-out panel: the first configuration of seed {seed0} where TPGP succeeds and the ablation fails (configuration 0 if there is none).\n"
    );
    Ok(())
}

/// Tables II and III, Figs. 11 and 12, and the same comparison on the other tasks.
fn baseline_comparison(run: &mut Run) -> Result<(), PaperError> {
    let seed0 = run.seed0();
    let tpgmm = Variant::TpGmmLqr;
    for (task, title, figure) in [
        (
            Task::TwoFrame,
            "Table II: TPGP vs TPGMM-LQR, two-frame task",
            "fig11_two_frame_tpgmm.png",
        ),
        (
            Task::ThreeFrame,
            "Table III: TPGP vs TPGMM-LQR, three-frame task",
            "fig12_three_frame_tpgmm.png",
        ),
        (Task::Letter, "Writing task (Fig. 8): TPGP vs TPGMM-LQR", "fig8_letter.png"),
        (Task::PickPlace, "Pick-and-place (3D): TPGP vs TPGMM-LQR", "fig_pick_place.png"),
    ] {
        let set0 = run.suite.set(task, seed0)?.clone();
        run.suite.get(task, Variant::Tpgp)?;
        run.suite.get(task, tpgmm)?;
        let done = &run.suite.done;
        let (tp, gm) = (&done[&(task, Variant::Tpgp)], &done[&(task, tpgmm)]);
        let md = &mut run.md;
        let _ = writeln!(md, "## {title}\n");
        *md +=
            &metrics_table(&[(tpgmm.label(), gm), (Variant::Tpgp.label(), tp)], set0.goals.len());
        let k = contrast_index(tp, gm, set0.test.len());
        let panels = train_test_panels(&set0, k);
        let others = [(tpgmm.label(), BASELINE_ORANGE, gm)];
        let view = if task == Task::PickPlace { " (top view)" } else { "" };
        run.figures.push(paths_figure(
            figure,
            &format!("{}: TPGP (coloured by relevance) and TPGMM-LQR (orange){view}", task.name()),
            &set0.frame_names,
            &panels,
            tp,
            &others,
        ));
        let _ = writeln!(md, "\n![{}]({figure})\n", task.name());
    }
    run.md += "Held-out panels: the first configuration where TPGP succeeds and TPGMM-LQR fails (configuration 0 if there is none).\n\n";
    Ok(())
}

/// Fig. 7: a third frame no demonstration visits.
fn irrelevant_frame(run: &mut Run) -> Result<(), PaperError> {
    let seed0 = run.seed0();
    let task = Task::TwoFrameIrrelevant;
    let tpgmm = Variant::TpGmmLqr;
    run.suite.get(task, Variant::Tpgp)?;
    run.suite.get(task, tpgmm)?;
    let done = &run.suite.done;
    let (ev, gm) = (&done[&(task, Variant::Tpgp)], &done[&(task, tpgmm)]);
    let md = &mut run.md;
    *md += "## Irrelevant frame (Fig. 7)\n\n";
    if let Some(model) = ev.first_model() {
        let mut alpha = vec![0.0; model.frames()];
        let (mut max_w, mut sum_w) = (0.0_f64, 0.0);
        let grid = 201;
        for i in 0..grid {
            model.classifier.weights(i as f64 / (grid - 1) as f64, &mut alpha);
            let w = alpha.last().copied().unwrap_or(0.0);
            max_w = max_w.max(w);
            sum_w += w / grid as f64;
        }
        let _ = writeln!(
            md,
            "Relevance of the irrelevant third frame over phi in [0, 1] (seed {seed0}): max {max_w:.3}, mean {sum_w:.4}.\n"
        );
        run.figures.push(relevance_figure(
            "fig7_irrelevant.png",
            "Relevance with an irrelevant third frame",
            &[(String::new(), model)],
            (900, 500),
        ));
        *md += "![Fig. 7](fig7_irrelevant.png)\n\n";
    }
    *md += &metrics_table(&[(tpgmm.label(), gm), (Variant::Tpgp.label(), ev)], 2);
    *md += "\n";
    Ok(())
}

/// Fig. 10: the J_g term on the three-frame task.
fn classifier_variance_term(run: &mut Run) -> Result<(), PaperError> {
    let task = Task::ThreeFrame;
    run.suite.get(task, Variant::Tpgp)?;
    run.suite.get(task, Variant::NoJg)?;
    let done = &run.suite.done;
    let (tp, nj) = (&done[&(task, Variant::Tpgp)], &done[&(task, Variant::NoJg)]);
    let md = &mut run.md;
    *md += "## The classifier's variance term J_g (Fig. 10, three-frame task)\n\n";
    *md += &metrics_table(&[(Variant::NoJg.label(), nj), (Variant::Tpgp.label(), tp)], 3);
    if let (Some(a), Some(b)) = (nj.first_model(), tp.first_model()) {
        let panels =
            [("(a) without J_g (λ_g = 0)".to_string(), a), ("(b) with J_g".to_string(), b)];
        run.figures.push(relevance_figure(
            "fig10_lambda_g.png",
            "Relevance on the three-frame task",
            &panels,
            (700, 450),
        ));
        *md += "\n![Fig. 10](fig10_lambda_g.png)\n\n";
    }
    Ok(())
}

/// Tables IV and V: number of demonstrations.
fn demonstration_counts(run: &mut Run) -> Result<(), PaperError> {
    let seed0 = run.seed0();
    let n_train = run.suite.n_train;
    let counts: Vec<usize> = if run.quick { vec![4, n_train] } else { vec![4, 6, 8, n_train] };
    run.md += "## Tables IV and V: number of demonstrations\n\n";
    run.md += "Each row trains on the first n training demonstrations; every row is tested on the same held-out configurations. Bold: significantly better than every other row.\n\n";
    for task in [Task::PickPlace, Task::TwoFrame] {
        let goals = run.suite.set(task, seed0)?.goals.len();
        let mut keys: Vec<Variant> = counts.iter().map(|&n| Variant::Demos(n)).collect();
        keys.extend([4, n_train].map(Variant::DemosNoVarMin));
        for &v in &keys {
            run.suite.get(task, v)?;
        }
        let _ = writeln!(run.md, "### {}\n", task.name());
        let suite = &run.suite;
        let rows: Vec<(String, &Evaluated)> =
            keys.iter().map(|&v| (v.label(), &suite.done[&(task, suite.resolve(v))])).collect();
        run.md += &metrics_table(&rows, goals);
        run.md += "\n";
    }
    Ok(())
}

/// The split the paper leaves open: cross-fitting against the disjoint split.
fn data_split(run: &mut Run) -> Result<(), PaperError> {
    run.md += "## Data split: cross-fitting vs the paper's disjoint split\n\n";
    run.md += "| task | cross-fit success train | test | disjoint success train | test | cross-fit Fréchet test | disjoint Fréchet test |\n|---|---:|---:|---:|---:|---:|---:|\n";
    for task in COMPARED {
        run.suite.get(task, Variant::Tpgp)?;
        run.suite.get(task, Variant::Disjoint)?;
        let done = &run.suite.done;
        let (a, b) = (&done[&(task, Variant::Tpgp)], &done[&(task, Variant::Disjoint)]);
        let (ta, sa, tb, sb) =
            (summarise(&a.train), summarise(&a.test), summarise(&b.train), summarise(&b.test));
        let _ = writeln!(
            run.md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            task.name(),
            pct(ta.success_rate),
            pct(sa.success_rate),
            pct(tb.success_rate),
            pct(sb.success_rate),
            fmt_distance(sa.frechet),
            fmt_distance(sb.frechet)
        );
    }
    run.md += "\n";
    Ok(())
}

/// Out-of-distribution configurations: every shift, TPGP against TPGMM-LQR.
fn out_of_distribution(run: &mut Run) -> Result<(), PaperError> {
    let seed0 = run.seed0();
    let n_test = run.suite.n_test;
    let tpgmm = Variant::TpGmmLqr;
    run.md += "## Out-of-distribution configurations\n\n";
    let [(plo, phv), (mlo, mhi), (ylo, yhi)] =
        [synth::PLANAR_MOTION, synth::PICK_PLACE_MOTION, synth::YAW_DRIFT_DEGREES]
            .map(|[a, b]| (a, b));
    let _ = writeln!(
        run.md,
        "Same models, new configurations outside the training range (`synth::Shift`): **far** (frames beyond the training area), **close** (frames closer together than any training pair), **start** (start moved off the fixed training start), **rotated** (pick-and-place frames tilted; planar training frames already take every yaw), **moving** (the frame of the last goal moves during the rollout: from a training-like pose it slides {}-{} units, pick-and-place {}-{} m, in a straight line while turning {}-{}° about the vertical, over the first {:.0} % of the skill's nominal duration, then rests; `synth::generate_moving`). Each cell: success / mean final error (distance between where the reproduction and the configuration's demonstration end; on the moving set the demonstration is for the frame's final pose). Bold: significantly lower final error than the other method (one-sided Mann-Whitney U, p < 0.05).\n",
        plo,
        phv,
        mlo,
        mhi,
        ylo,
        yhi,
        100.0 * synth::MOTION_END
    );
    let _ = writeln!(
        run.md,
        "On the moving set every method sees, at each of its ticks, only the frame poses of that tick: TPGP passes them to its step (tick k at time k c_phi, running at least the nominal 1 / c_phi ticks, phi held at 1 once it gets there); TPGMM-LQR recomputes the product of its frame Gaussians and the GMR reference with them and re-solves its LQR over the remaining horizon, {TPGMM_REPLANS} times per skill (receding horizon, `TpGmm::reproduce_moving`). A goal on the moving frame counts as reached when the reproduction comes within the tolerance of where the frame is at that instant (`evaluation::score_moving`).\n"
    );
    run.md += "| task | method |";
    for shift in Shift::ALL {
        let _ = write!(run.md, " {shift} |");
    }
    run.md += "\n|---|---|";
    run.md += &"---:|".repeat(Shift::ALL.len());
    run.md += "\n";
    for task in COMPARED {
        let methods = [Variant::Tpgp, tpgmm];
        let mut cells: Vec<Vec<String>> = vec![Vec::new(); methods.len()];
        for shift in Shift::ALL {
            if !shift.applies_to(task) {
                for c in &mut cells {
                    c.push("n/a".into());
                }
                continue;
            }
            let a = run.suite.get_ood(task, methods[0], shift)?.to_vec();
            let b = run.suite.get_ood(task, methods[1], shift)?.to_vec();
            for (m, (own, other)) in [(&a, &b), (&b, &a)].into_iter().enumerate() {
                let s = summarise(own);
                let fe = fmt_distance(s.final_error);
                let fe = if significantly_lower(own, other, Metric::FinalError) {
                    format!("**{fe}**")
                } else {
                    fe
                };
                cells[m].push(format!("{} / {fe}", pct(s.success_rate)));
            }
        }
        for (m, c) in methods.iter().zip(cells) {
            let _ = writeln!(run.md, "| {} | {} | {} |", task.name(), m.label(), c.join(" | "));
        }
    }
    let task = Task::TwoFrame;
    let what = |shift: Shift| move || format!("generating {task} shifted {shift} (seed {seed0})");
    let far = within(generate_shifted(task, Shift::Far, n_test, seed0), what(Shift::Far))?;
    let start = within(generate_shifted(task, Shift::Start, n_test, seed0), what(Shift::Start))?;
    let moving = within(generate_moving(task, n_test, seed0), what(Shift::Moving))?;
    let names = run.suite.set(task, seed0)?.frame_names.clone();
    if let (Some(f), Some(s0), Some(m)) = (far.first(), start.first(), moving.first()) {
        let panels = vec![
            ("frames far".to_string(), f, Pick::Ood(Shift::Far, 0)),
            ("start moved".to_string(), s0, Pick::Ood(Shift::Start, 0)),
            (
                "frame 2 moving (drawn where it comes to rest)".to_string(),
                &m.demonstration,
                Pick::Ood(Shift::Moving, 0),
            ),
        ];
        let done = &run.suite.done;
        let (tp, gm) = (&done[&(task, Variant::Tpgp)], &done[&(task, tpgmm)]);
        let others = [(tpgmm.label(), BASELINE_ORANGE, gm)];
        run.figures.push(paths_figure(
            "fig_ood_two_frame.png",
            "Out of distribution, two-frame task: TPGP and TPGMM-LQR (orange)",
            &names,
            &panels,
            tp,
            &others,
        ));
        run.md += "\n![OOD](fig_ood_two_frame.png)\n\n";
    }
    Ok(())
}

/// Paper-faithful TPGP, the default and TPGMM-LQR side by side on every task.
fn generalisation(run: &mut Run) -> Result<(), PaperError> {
    let md = &mut run.md;
    *md += "## Generalisation: paper-faithful TPGP, default TPGP and TPGMM-LQR\n\n";
    *md += "`TPGP (paper)` is `TrainConfig::paper()` (zero-mean local GPs, disjoint split, no attractor, eq. 18 as written); `TPGP` the default configuration (cross-fitted classifier, the phase attractor `crate::attractor` with its feedforward, progress votes bounded so phi never decreases, `StepGains::monotone_phi`, the phase gate, `StepGains::gate`, and confidence-weighted blending, `StepGains::confidence` 1). Success on training, held-out and each out-of-distribution set (**moving**: a frame that moves during the rollout, see above), then the distances. The switches tried to improve the default (explicit mean function, confidence-weighted blending, speed-weighted classifier, validation-tuned gains, the phase attractor, bounded progress votes, the phase gate) are measured over six other seeds in `docs/generalisation.md`; of those the attractor (with its feedforward), the bounded votes, the phase gate and confidence blending are on by default; the next section changes each alone.\n\n";
    *md += "| task | method | success train | test |";
    for shift in Shift::ALL {
        let _ = write!(md, " {shift} |");
    }
    *md += "\n|---|---|---:|---:|";
    *md += &"---:|".repeat(Shift::ALL.len());
    *md += "\n";
    // The distances on the same three sets: training, held-out, and out of distribution
    // (every shift that applies, pooled).
    let mut distances = String::from(
        "\nMean distances on the training, held-out and out-of-distribution (OOD: every set above pooled) configurations; goal distances per goal, in the task's goal order.\n\n| task | method | goal distances train | test | OOD | Fréchet train | test | OOD | final error train | test | OOD |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for task in COMPARED {
        for v in [Variant::Paper, Variant::Tpgp, Variant::TpGmmLqr] {
            let mut cells = Vec::new();
            for shift in Shift::ALL {
                if shift.applies_to(task) {
                    cells.push(pct(summarise(run.suite.get_ood(task, v, shift)?).success_rate));
                } else {
                    cells.push("n/a".into());
                }
            }
            let ood = summarise(&run.suite.pooled_ood(task, v)?);
            let ev = run.suite.get(task, v)?;
            let sets = [summarise(&ev.train), summarise(&ev.test), ood];
            let _ = writeln!(
                run.md,
                "| {} | {} | {} | {} | {} |",
                task.name(),
                v.label(),
                pct(sets[0].success_rate),
                pct(sets[1].success_rate),
                cells.join(" | "),
            );
            let goals = sets.iter().map(|s| {
                s.goal_distances.iter().map(|&d| fmt_distance(d)).collect::<Vec<_>>().join(", ")
            });
            let frechet = sets.iter().map(|s| fmt_distance(s.frechet));
            let final_error = sets.iter().map(|s| fmt_distance(s.final_error));
            let row: Vec<String> = goals.chain(frechet).chain(final_error).collect();
            let _ =
                writeln!(distances, "| {} | {} | {} |", task.name(), v.label(), row.join(" | "));
        }
    }
    run.md += &distances;
    run.md += "\n";
    Ok(())
}

/// Each switch alone on top of the default (the issue asks for each in the results table).
fn switches(run: &mut Run) -> Result<(), PaperError> {
    run.md += "## Generalisation switches, one at a time\n\n";
    let (tasks, switches): (&[Task], Vec<Switch>) = if run.quick {
        // Debug-build tests run --quick: one task, and no validation tuning (minutes there).
        let searched = [Switch::Tuned, Switch::Selected];
        (&[Task::TwoFrame], Switch::ALL.into_iter().filter(|s| !searched.contains(s)).collect())
    } else {
        (&COMPARED, Switch::ALL.to_vec())
    };
    run.md += "The default with one switch changed: **+** switched on (off by default), **-** a part of the default switched off. Why each is on or off, over six other seeds: `docs/generalisation.md`. OOD: every out-of-distribution set pooled.";
    if run.quick {
        run.md += " With `--quick`: two_frame only, and no validation-tuned or -selected row.";
    }
    run.md += "\n\n| task | configuration | success test | OOD | Fréchet test | final error test | OOD |\n|---|---|---:|---:|---:|---:|---:|\n";
    for &task in tasks {
        for v in std::iter::once(Variant::Tpgp).chain(switches.iter().map(|&s| Variant::Switch(s)))
        {
            let oo = summarise(&run.suite.pooled_ood(task, v)?);
            let te = summarise(&run.suite.get(task, v)?.test);
            let _ = writeln!(
                run.md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                task.name(),
                v.label(),
                pct(te.success_rate),
                pct(oo.success_rate),
                fmt_distance(te.frechet),
                fmt_distance(te.final_error),
                fmt_distance(oo.final_error)
            );
        }
    }
    run.md += "\n";
    Ok(())
}
