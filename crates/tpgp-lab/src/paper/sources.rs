//! Data `synth` did not write, scored as the synthetic tasks are (issue 17 item 5): the second
//! generator's scenes ([`crate::approach`]: other dynamics, dwells, arbitrary rotations,
//! millimetres, a distractor frame) and sets given from outside, such as the LASA handwriting
//! shapes that scripts/lasa.py places into two-frame tasks (human demonstrations).

use nalgebra::Vector3;
use tpgp_core::demo::Demonstration;

use super::PaperError;
use super::experiments::Run;
use super::report::{fmt_distance, pct};
use super::suite::{MethodError, Switch, Trained, Variant, within};
use crate::approach::{self, Scene, SceneShift};
use crate::evaluation::{Outcome, score, summarise};
use crate::synth::TaskSet;

/// A demonstration set from outside the generators, with its own held-out recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalSet {
    /// Name in the tables (e.g. `lasa Angle`).
    pub name: String,
    /// Training and held-out demonstrations, the goals and their tolerance.
    pub set: TaskSet<String>,
}

/// The methods compared here: the default, what `tpgp train` trains (the validation choice),
/// the paper's method as written and the baseline.
const METHODS: [Variant; 4] =
    [Variant::Tpgp, Variant::Switch(Switch::Selected), Variant::Paper, Variant::TpGmmLqr];

/// One method's outcomes on one source, pooled over the seeds.
#[derive(Default)]
struct Scored {
    test: Vec<Outcome>,
    /// Per out-of-distribution shift that applies.
    shifted: Vec<(SceneShift, Vec<Outcome>)>,
    /// Largest relevance of a frame no demonstration visits along any held-out rollout
    /// (TPGP only; `None` when the source has no such frame).
    unvisited_alpha: Option<f64>,
}

/// Outcomes of `method` on `configs` (each one's start and frames), side by side on every
/// core, and the largest relevance any of the `unvisited` frames got along them.
fn score_configs<T: Sync>(
    method: &Trained,
    set: &TaskSet<T>,
    configs: &[Demonstration],
    unvisited: &[usize],
) -> Result<(Vec<Outcome>, f64), MethodError> {
    let results = tpgp_core::parallel::map(configs, |d| -> Result<_, MethodError> {
        let start = d.positions().first().copied().unwrap_or_else(Vector3::zeros);
        let r = method.reproduce(&start, d.frames())?;
        let alpha = r
            .alpha
            .iter()
            .flatten()
            .flat_map(|row| unvisited.iter().filter_map(|&m| row.get(m).copied()));
        let peak = alpha.fold(0.0_f64, f64::max);
        Ok((score(set, d, &r.positions), peak))
    });
    let mut outcomes = Vec::with_capacity(configs.len());
    let mut peak = 0.0_f64;
    for result in results {
        let (o, p) = result?;
        outcomes.push(o);
        peak = peak.max(p);
    }
    Ok((outcomes, peak))
}

/// `variant` trained on `set`'s demonstrations and scored on its held-out configurations.
fn train_and_score<T: Sync>(
    variant: Variant,
    set: &TaskSet<T>,
    unvisited: &[usize],
    what: &str,
) -> Result<(Trained, Vec<Outcome>, f64), PaperError> {
    let method = within(variant.fit(&set.train, &set.frame_names), || format!("training {what}"))?;
    let (test, peak) = within(score_configs(&method, set, &set.test, unvisited), || what.into())?;
    Ok((method, test, peak))
}

fn scene_scores(run: &Run, scene: Scene, variant: Variant) -> Result<Scored, PaperError> {
    let (n_train, n_test) = (run.suite.n_train, run.suite.n_test);
    let shifts: Vec<SceneShift> =
        SceneShift::ALL.into_iter().filter(|s| s.applies_to(scene)).collect();
    let mut out =
        Scored { shifted: shifts.iter().map(|&s| (s, Vec::new())).collect(), ..Scored::default() };
    let unvisited = scene.unvisited_frames();
    for &seed in &run.suite.seeds {
        let what = format!("{} on {} (seed {seed})", variant.label(), scene.name());
        let set = within(approach::generate(scene, n_train, n_test, seed), || {
            format!("generating {} with seed {seed}", scene.name())
        })?;
        let (method, test, peak) = train_and_score(variant, &set, unvisited, &what)?;
        out.test.extend(test);
        if method.model().is_some() && !unvisited.is_empty() {
            out.unvisited_alpha = Some(out.unvisited_alpha.unwrap_or(0.0).max(peak));
        }
        for (shift, outcomes) in &mut out.shifted {
            let configs = within(approach::generate_shifted(scene, *shift, n_test, seed), || {
                format!("generating {} shifted {} with seed {seed}", scene.name(), shift.name())
            })?;
            let (o, _) = within(score_configs(&method, &set, &configs, &[]), || {
                format!("{what} shifted {}", shift.name())
            })?;
            outcomes.extend(o);
        }
    }
    Ok(out)
}

/// The table row of one method on one source.
fn row(source: &str, variant: Variant, s: &Scored) -> String {
    let test = summarise(&s.test);
    let shifted = |shift: SceneShift| {
        s.shifted
            .iter()
            .find(|(x, _)| *x == shift)
            .map_or("-".to_string(), |(_, o)| pct(summarise(o).success_rate))
    };
    let farthest_goal =
        s.test.iter().flat_map(|o| o.goal_distances.iter().copied()).fold(0.0_f64, f64::max);
    format!(
        "| {source} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
        variant.label(),
        pct(test.success_rate),
        shifted(SceneShift::Far),
        shifted(SceneShift::Start),
        shifted(SceneShift::Tilted),
        fmt_distance(test.frechet),
        fmt_distance(test.final_error),
        fmt_distance(farthest_goal),
        s.unvisited_alpha.map_or("-".to_string(), |a| format!("{a:.3}")),
    )
}

/// The section: every method on the second generator's scenes and on the external sets.
pub(crate) fn data_we_did_not_write(run: &mut Run) -> Result<(), PaperError> {
    let (scenes, methods): (&[Scene], &[Variant]) =
        if run.quick { (&[Scene::Reach], &METHODS[..1]) } else { (&Scene::ALL, &METHODS) };
    let mut md = String::from("## Data we did not write with `synth`\n\n");
    md += "The second generator (`tpgp_lab::approach`, written independently of `synth`: a critically damped hand tracking a wandering setpoint, goals approached along an axis fixed in their frame and dwelt on, frames at any yaw (and in 3D tilted up to 45 degrees), millimetres, measurement noise and recording rates of 30-120 Hz): approach_reach is planar with a distractor frame no demonstration comes within 100 mm of (tolerance 15 mm); approach_grasp_place is 3D with a gripper (tolerance 20 mm, the issue's 2 cm). Same seeds, demonstration and held-out counts as above; far, start and tilted are its out-of-distribution sets (frames farther out, the start moved, approach axes tilted 55-75 degrees). Goal distance is the largest distance from a held-out reproduction to one of its goals (every goal within it in every configuration). Unvisited alpha: the distractor's largest relevance along every held-out rollout.";
    if !run.external.is_empty() {
        md += " External sets (`--lasa`): human demonstrations, each held-out recording a demonstration and a frame configuration training never saw; no out-of-distribution sets.";
    }
    if run.quick {
        md += " With `--quick`: approach_reach and the default only.";
    }
    md += "\n\n| data | method | success test | far | start | tilted | Fréchet test | final error test | goal distance, largest | unvisited alpha |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for &scene in scenes {
        for &variant in methods {
            let scored = scene_scores(run, scene, variant)?;
            md += &row(scene.name(), variant, &scored);
        }
    }
    for external in run.external.clone() {
        for &variant in methods {
            let what = format!("{} on {}", variant.label(), external.name);
            let (_, test, _) = train_and_score(variant, &external.set, &[], &what)?;
            md += &row(&external.name, variant, &Scored { test, ..Scored::default() });
        }
    }
    run.md += &md;
    run.md += "\n";
    Ok(())
}
