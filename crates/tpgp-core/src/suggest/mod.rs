//! Where to demonstrate next: frame configurations for which the model is least reliable.
//!
//! [`suggest`] draws candidate configurations (a pose for every frame) deterministically for a
//! seed from a region, [`FrameBounds`]: the range of the demonstrated frame poses by default,
//! a box given by the user, or with [`SuggestConfig::around`] the neighbourhood of one
//! configuration within it. Each candidate is rolled out from the start and scored
//! ([`score`]: the rollout's relative predictive variance plus a penalty per missed goal); the
//! `n` least reliable come back, no two closer than [`SuggestConfig::min_separation`] of the
//! region, so that the user is not asked for the same demonstration twice.
//!
//! The start is [`SuggestConfig::start`] when given, else the `around` configuration's, else
//! the mean of the demonstrations' first positions: one rollout per candidate, from where the
//! skill usually starts (scoring from every demonstration's start would cost a rollout per
//! demonstration and candidate).

mod bounds;
mod score;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use bounds::{CONTAINS_TOLERANCE, FrameBounds, FrameBox};
pub use score::{Goal, Score, Scorer, score};

use crate::geometry::Pose;
use crate::model::{InvalidModel, Model};
use crate::rollout::RolloutError;

/// Errors of [`suggest`] and [`score`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SuggestError {
    /// A count was zero.
    #[error("{what} is 0; expected at least 1")]
    Zero {
        /// "n" or "candidates".
        what: &'static str,
    },
    /// Fewer candidates than suggestions asked for.
    #[error("{n} suggestions asked for from {candidates} candidates; expected candidates >= n")]
    TooFewCandidates {
        /// Suggestions asked for.
        n: usize,
        /// Candidates to draw.
        candidates: usize,
    },
    /// The model keeps no training demonstrations and what they would give was not given.
    #[error(
        "the model keeps no training demonstrations (a file from before they were kept), so \
         {needed} must be given; retrain the model or give it"
    )]
    NoDemonstrations {
        /// What is missing: "the box" or "the start".
        needed: &'static str,
    },
    /// A list had another number of frames than the model.
    #[error("{what} has {got} frames; the model has {expected}")]
    FrameCount {
        /// Which list.
        what: &'static str,
        /// The model's frames.
        expected: usize,
        /// Frames given.
        got: usize,
    },
    /// A box's range is not finite, empty, more than a turn of yaw, or off the plane in 2D.
    #[error(
        "box of frame {frame}: {axis} range is [{min}, {max}]; expected finite numbers with \
         min <= max (yaw at most 2 pi apart, z = 0 for a 2D model)"
    )]
    BadBox {
        /// Frame index.
        frame: usize,
        /// "x", "y", "z" or "yaw".
        axis: &'static str,
        /// The range's lower end.
        min: f64,
        /// The range's upper end.
        max: f64,
    },
    /// A box was given with the wrong number of values.
    #[error("box of frame {frame}: {got} values given; expected {expected}")]
    BoxValues {
        /// Frame index.
        frame: usize,
        /// Values given.
        got: usize,
        /// The layout expected.
        expected: &'static str,
    },
    /// A setting is out of range.
    #[error("{what} is {value}; expected {expected}")]
    BadSetting {
        /// Which setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The range it must be in.
        expected: &'static str,
    },
    /// The start is off the plane of a 2D model or not finite.
    #[error("the start ({x}, {y}, {z}) is not finite, or off the plane (z != 0) of a 2D model")]
    BadStart {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
    },
    /// The model cannot be stepped.
    #[error("invalid model: {0}")]
    Model(#[from] InvalidModel),
    /// A rollout failed.
    #[error("rollout: {0}")]
    Rollout(#[from] RolloutError),
}

/// A configuration to search around: its start and frame poses (a recording's, say).
#[derive(Debug, Clone, PartialEq)]
pub struct Around {
    /// Start position.
    pub start: Vector3<f64>,
    /// One pose per model frame.
    pub frames: Vec<Pose>,
}

/// What [`suggest`] does.
#[derive(Debug, Clone, PartialEq)]
pub struct SuggestConfig {
    /// Suggestions to return.
    pub n: usize,
    /// Candidate configurations to draw and score (one rollout each).
    pub candidates: usize,
    /// Seed of the candidates.
    pub seed: u64,
    /// The region; default [`FrameBounds::demonstrated`] from the model's demonstrations.
    pub bounds: Option<FrameBounds>,
    /// Search only near this configuration (within [`SuggestConfig::radius`] of the region),
    /// and start from its start.
    pub around: Option<Around>,
    /// Start position; default the `around` start, else the demonstrations' mean start.
    pub start: Option<Vector3<f64>>,
    /// With `around`, the half-width of the neighbourhood as a share of the region's extent
    /// on every axis (0..=1).
    pub radius: f64,
    /// No suggestion closer to a better-ranked one than this share of the searched region on
    /// every axis ([`FrameBounds::separation`]), while candidates allow it (0..=1).
    pub min_separation: f64,
}

impl Default for SuggestConfig {
    fn default() -> Self {
        Self {
            n: 5,
            candidates: 256,
            seed: 0,
            bounds: None,
            around: None,
            start: None,
            radius: 0.25,
            min_separation: 0.1,
        }
    }
}

/// One suggested configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suggestion {
    /// 1 for the least reliable.
    pub rank: usize,
    /// A pose per model frame.
    pub frames: Vec<Pose>,
    /// Its score.
    pub score: Score,
}

/// What [`suggest`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suggestions {
    /// Least reliable first.
    pub suggestions: Vec<Suggestion>,
    /// The start every candidate was rolled out from.
    pub start: Vector3<f64>,
    /// The region the candidates were drawn from.
    pub region: FrameBounds,
    /// The bounds the region lies in (the region itself without `around`).
    pub bounds: FrameBounds,
    /// Candidates scored.
    pub candidates: usize,
    /// The goals the scores checked.
    pub goals: Vec<Goal>,
}

/// The `config.n` configurations where `model` is least reliable (module documentation).
pub fn suggest(model: &Model, config: &SuggestConfig) -> Result<Suggestions, SuggestError> {
    check(config)?;
    let (dim, frames) = (model.dim, model.frames());
    let bounds = match &config.bounds {
        Some(b) => b.clone(),
        None => FrameBounds::demonstrated(demos(model, "the box")?, frames)?,
    };
    bounds.validate(dim, frames)?;
    let region = match &config.around {
        Some(a) => {
            if a.frames.len() != frames {
                let got = a.frames.len();
                return Err(SuggestError::FrameCount {
                    what: "the around configuration",
                    expected: frames,
                    got,
                });
            }
            bounds.around(&a.frames, config.radius)
        }
        None => bounds.clone(),
    };
    let start = match (config.start, &config.around) {
        (Some(s), _) => s,
        (None, Some(a)) => a.start,
        (None, None) => mean_start(demos(model, "the start")?),
    };
    if !start.iter().all(|v| v.is_finite()) || (dim == 2 && start.z != 0.0) {
        return Err(SuggestError::BadStart { x: start.x, y: start.y, z: start.z });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let candidates: Vec<Vec<Pose>> =
        (0..config.candidates).map(|_| region.sample(dim, &mut rng)).collect();
    let scorer = Scorer::new(model)?;
    let scores = crate::parallel::map(&candidates, |c| scorer.score(&start, c));
    let scores = scores.into_iter().collect::<Result<Vec<_>, _>>()?;
    let chosen = pick(&region, &candidates, &scores, config.n, config.min_separation);
    let suggestions = chosen
        .into_iter()
        .enumerate()
        .map(|(r, i)| Suggestion { rank: r + 1, frames: candidates[i].clone(), score: scores[i] })
        .collect();
    Ok(Suggestions {
        suggestions,
        start,
        region,
        bounds,
        candidates: config.candidates,
        goals: scorer.goals().to_vec(),
    })
}

fn check(config: &SuggestConfig) -> Result<(), SuggestError> {
    if config.n == 0 {
        return Err(SuggestError::Zero { what: "n" });
    }
    if config.candidates == 0 {
        return Err(SuggestError::Zero { what: "candidates" });
    }
    if config.candidates < config.n {
        return Err(SuggestError::TooFewCandidates { n: config.n, candidates: config.candidates });
    }
    for (what, value) in [("radius", config.radius), ("min_separation", config.min_separation)] {
        if !(0.0..=1.0).contains(&value) {
            return Err(SuggestError::BadSetting { what, value, expected: "a number in 0..=1" });
        }
    }
    Ok(())
}

fn demos<'a>(
    model: &'a Model,
    needed: &'static str,
) -> Result<&'a [crate::demo::Demonstration], SuggestError> {
    match &model.demonstrations {
        Some(d) if !d.is_empty() => Ok(d),
        _ => Err(SuggestError::NoDemonstrations { needed }),
    }
}

/// Mean of the demonstrations' first positions: the default start of [`suggest`].
pub fn mean_start(demos: &[crate::demo::Demonstration]) -> Vector3<f64> {
    let firsts: Vec<Vector3<f64>> =
        demos.iter().filter_map(|d| d.positions().first().copied()).collect();
    firsts.iter().fold(Vector3::zeros(), |a, p| a + p) / firsts.len().max(1) as f64
}

/// Indices of the `n` best-scored candidates (highest first, ties to the lower index),
/// skipping any closer than `min_separation` to one already taken; if that leaves fewer than
/// `n`, the best of the skipped fill up.
fn pick(
    region: &FrameBounds,
    candidates: &[Vec<Pose>],
    scores: &[Score],
    n: usize,
    min_separation: f64,
) -> Vec<usize> {
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| scores[b].total.total_cmp(&scores[a].total).then(a.cmp(&b)));
    let mut chosen: Vec<usize> = Vec::with_capacity(n);
    for &i in &order {
        if chosen.len() == n {
            break;
        }
        let far = chosen
            .iter()
            .all(|&j| region.separation(&candidates[i], &candidates[j]) >= min_separation);
        if far {
            chosen.push(i);
        }
    }
    for &i in &order {
        if chosen.len() == n {
            break;
        }
        if !chosen.contains(&i) {
            chosen.push(i);
        }
    }
    // Fill-ups keep the ranking by score.
    chosen.sort_by(|&a, &b| scores[b].total.total_cmp(&scores[a].total).then(a.cmp(&b)));
    chosen
}
