//! Human demonstrations placed into two-frame tasks at any configuration: the LASA handwriting
//! shapes, which `python3 scripts/lasa.py OUT` exports as `OUT/SHAPE/human.json` beside its
//! MCAP recordings, placed as that script places them (its module doc): the shape expressed in
//! a `start` frame, anchored by its first point, and in a `goal` frame, anchored by its last
//! (LASA shapes end at their origin), blended by a smooth step over the demonstration. The
//! trajectory is what a person drew; only its placement is ours. For benchmarks that choose
//! where the next demonstration goes (`tpgp bench active`).

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use rand::Rng;
use serde::Deserialize;
use tpgp_core::Pose;
use tpgp_core::demo::{DemoError, Demonstration};

use crate::synth::{Goal, TaskSet};

/// LASA units (about mm; a shape spans about 45) within which the goal counts as reached, as in
/// docs/generalisation.md.
pub const LASA_TOLERANCE: f64 = 2.0;

/// How many of a shape's human demonstrations (the first ones) training draws from; the others
/// demonstrate the held-out configurations (LASA has 7 per shape).
pub const TRAIN_HUMANS: usize = 5;

/// One shape's human demonstrations, in the order of the data set.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanShape {
    /// The shape's name in the data set.
    pub shape: String,
    /// Sample times of each demonstration (seconds).
    pub times: Vec<Vec<f64>>,
    /// Planar positions of each demonstration (LASA units).
    pub positions: Vec<Vec<[f64; 2]>>,
}

/// What went wrong reading or placing the human demonstrations.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HumanError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not what scripts/lasa.py writes.
    #[error("{path}: {why}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// Placement needs the `start` and `goal` frames and a demonstration of 2 or more samples.
    #[error("cannot place human demonstration {index}: {why}")]
    Place {
        /// The demonstration.
        index: usize,
        /// What is missing.
        why: String,
    },
    /// A placed demonstration failed validation.
    #[error("placed demonstration: {0}")]
    Demo(#[from] DemoError),
}

impl HumanShape {
    /// Read `path` (a `human.json` of scripts/lasa.py): more than [`TRAIN_HUMANS`]
    /// demonstrations, each with as many times as positions.
    pub fn read(path: &Path) -> Result<Self, HumanError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| HumanError::Io { path: path.into(), source })?;
        let format = |why: String| HumanError::Format { path: path.into(), why };
        let shape: HumanShape = serde_json::from_str(&text).map_err(|e| format(e.to_string()))?;
        if shape.positions.len() <= TRAIN_HUMANS || shape.times.len() != shape.positions.len() {
            return Err(format(format!(
                "expected more than {TRAIN_HUMANS} demonstrations with times and positions each, got {} and {}",
                shape.times.len(),
                shape.positions.len()
            )));
        }
        if let Some(i) = (0..shape.times.len())
            .find(|&i| shape.times[i].len() != shape.positions[i].len() || shape.times[i].len() < 2)
        {
            return Err(format(format!(
                "demonstration {i}: {} times for {} positions (at least 2 each)",
                shape.times[i].len(),
                shape.positions[i].len()
            )));
        }
        Ok(shape)
    }

    /// Human demonstration `index` placed between the `start` and `goal` frames of `frames`.
    pub fn place(&self, index: usize, frames: &[Pose]) -> Result<Demonstration, HumanError> {
        let why = |why: String| HumanError::Place { index, why };
        let [a, b] = frames else {
            return Err(why(format!("{} frames given, expected start and goal", frames.len())));
        };
        let (Some(pos), Some(times)) = (self.positions.get(index), self.times.get(index)) else {
            return Err(why(format!("the shape has {} demonstrations", self.positions.len())));
        };
        let local = |p: &[f64; 2]| Vector3::new(p[0], p[1], 0.0);
        let n = pos.len();
        let Some(p0) = pos.first().filter(|_| n >= 2).map(local) else {
            return Err(why(format!("{n} samples, at least 2 needed")));
        };
        let placed = pos
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let s = i as f64 / (n - 1) as f64;
                let w = s * s * (3.0 - 2.0 * s);
                let from_start = a.point_to_world(&(local(p) - p0));
                let from_goal = b.point_to_world(&local(p));
                from_start * (1.0 - w) + from_goal * w
            })
            .collect();
        Ok(Demonstration::new(2, times.clone(), placed, frames.to_vec())?)
    }

    /// The start position and the frames (`start`, `goal`) drawn as scripts/lasa.py draws
    /// them: the start frame within 20 of the origin at any yaw, the goal 60-100 away at any
    /// bearing and yaw. The start position is the start frame's origin.
    pub fn random_configuration(rng: &mut impl Rng) -> (Vector3<f64>, Vec<Pose>) {
        let a = Vector3::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0), 0.0);
        let yaw_a = rng.random_range(-PI..PI);
        let (bearing, reach) = (rng.random_range(-PI..PI), rng.random_range(60.0..100.0));
        let b = a + Vector3::new(bearing.cos(), bearing.sin(), 0.0) * reach;
        let yaw_b = rng.random_range(-PI..PI);
        let pose = |p: Vector3<f64>, yaw: f64| Pose {
            translation: p,
            rotation: nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        };
        (a, vec![pose(a, yaw_a), pose(b, yaw_b)])
    }

    /// `n_train` training demonstrations (humans drawn from the first [`TRAIN_HUMANS`]) and
    /// `n_test` held-out ones (the other humans in turn), each at its own configuration from
    /// `rng`; the goal is the goal frame's origin.
    pub fn task_set(
        &self,
        n_train: usize,
        n_test: usize,
        rng: &mut impl Rng,
    ) -> Result<TaskSet<String>, HumanError> {
        let held_out = self.positions.len().saturating_sub(TRAIN_HUMANS);
        if held_out == 0 {
            return Err(HumanError::Place {
                index: TRAIN_HUMANS,
                why: format!("none to hold out: the shape has {}", self.positions.len()),
            });
        }
        let mut one = |human: usize| {
            let (_, frames) = Self::random_configuration(rng);
            self.place(human, &frames)
        };
        let train = (0..n_train).map(|i| one(i % TRAIN_HUMANS)).collect::<Result<Vec<_>, _>>()?;
        let test =
            (0..n_test).map(|j| one(TRAIN_HUMANS + j % held_out)).collect::<Result<Vec<_>, _>>()?;
        Ok(TaskSet {
            task: self.shape.clone(),
            dim: 2,
            frame_names: vec!["start".into(), "goal".into()],
            goals: vec![Goal { frame: 1, local: Vector3::zeros() }],
            tolerance: LASA_TOLERANCE,
            train,
            test,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> HumanShape {
        // A quarter circle ending at its origin.
        let n = 21;
        let positions: Vec<Vec<[f64; 2]>> = (0..7)
            .map(|k| {
                (0..n)
                    .map(|i| {
                        let t = (i as f64 / (n - 1) as f64) * PI / 2.0;
                        let r = 30.0 + k as f64;
                        [r * t.cos(), r * t.sin() - r]
                    })
                    .collect()
            })
            .collect();
        let times = vec![(0..n).map(|i| i as f64 * 0.1).collect(); 7];
        HumanShape { shape: "arc".into(), times, positions }
    }

    #[test]
    fn placement_starts_at_the_start_frame_and_ends_at_the_goal() {
        let s = shape();
        let start = Pose::planar(5.0, -3.0, 0.7).unwrap();
        let goal = Pose::planar(80.0, 20.0, -2.0).unwrap();
        let d = s.place(2, &[start, goal]).unwrap();
        let (first, last) = (d.positions()[0], *d.positions().last().unwrap());
        assert!((first - start.translation).norm() < 1e-12, "{first:?}");
        assert!((last - goal.translation).norm() < 1e-12, "{last:?}");
        // Midway, the blend of the two placements with equal weights.
        let p = Vector3::new(s.positions[2][10][0], s.positions[2][10][1], 0.0);
        let p0 = Vector3::new(s.positions[2][0][0], s.positions[2][0][1], 0.0);
        let mid = (start.point_to_world(&(p - p0)) + goal.point_to_world(&p)) * 0.5;
        assert!((d.positions()[10] - mid).norm() < 1e-12);
    }

    #[test]
    fn sets_keep_training_and_held_out_humans_apart() {
        use rand::SeedableRng;
        let s = shape();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let set = s.task_set(6, 4, &mut rng).unwrap();
        assert_eq!((set.train.len(), set.test.len()), (6, 4));
        // Which human each demonstration is: the one that, placed at its frames, gives it.
        assert!(matches!(s.place(7, set.train[0].frames()), Err(HumanError::Place { .. })));
        assert!(matches!(s.place(0, &set.train[0].frames()[..1]), Err(HumanError::Place { .. })));
        let human = |d: &Demonstration| {
            (0..7).find(|&k| s.place(k, d.frames()).unwrap().positions() == d.positions())
        };
        let train: Vec<_> = set.train.iter().map(human).collect();
        let test: Vec<_> = set.test.iter().map(human).collect();
        assert_eq!(train, [0, 1, 2, 3, 4, 0].map(Some));
        assert_eq!(test, [5, 6, 5, 6].map(Some));
        // Goal 60-100 from the start, the start position at the start frame.
        for d in set.train.iter().chain(&set.test) {
            let (a, b) = (d.frames()[0].translation, d.frames()[1].translation);
            assert!((60.0..100.0).contains(&(b - a).norm()));
            assert!((d.positions()[0] - a).norm() < 1e-12);
        }
    }
}
