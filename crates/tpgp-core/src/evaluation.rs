//! Scoring reproductions the way the paper's section V does, and comparing two methods.
//!
//! One [`Outcome`] per frame configuration: the order-free distance to each goal, the Frechet
//! distance to that configuration's demonstration, whether the goals were reached in order and
//! the final error (how far the reproduction ends from where the demonstration ends). [`Summary`] averages them; [`compare`] asks, metric by
//! metric, whether one method's values are significantly lower than another's (one-sided
//! Mann-Whitney U, as the paper's bold entries).

use nalgebra::Vector3;

use crate::demo::Demonstration;
use crate::metrics::{MannWhitney, final_error, frechet, goal_distances, mann_whitney_u};
use crate::synth::TaskSet;

/// Significance level of the paper's tables.
pub const SIGNIFICANCE: f64 = 0.05;

/// Metrics of one reproduction on one frame configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Smallest distance from the reproduction to each goal, in the task's goal order.
    pub goal_distances: Vec<f64>,
    /// Discrete Frechet distance to the configuration's demonstration.
    pub frechet: f64,
    /// Every goal reached within the task's tolerance, in order.
    pub success: bool,
    /// Distance from the reproduction's last point to the demonstration's last point: where
    /// the skill should come to rest (the last goal, or past it when the skill retreats).
    pub final_error: f64,
}

/// Score `path`, a reproduction for the frame configuration of `demo` (one of `set`'s
/// training or test demonstrations).
///
/// An empty path (a method that failed) scores infinitely far from everything.
pub fn score(set: &TaskSet, demo: &Demonstration, path: &[Vector3<f64>]) -> Outcome {
    let goals = set.world_goals(demo.frames());
    Outcome {
        goal_distances: goal_distances(path, &goals),
        frechet: frechet(path, demo.positions()),
        success: crate::metrics::ordered_success(path, &goals, set.tolerance),
        final_error: demo.positions().last().map_or(f64::INFINITY, |g| final_error(path, g)),
    }
}

/// A scalar metric of an [`Outcome`], lower is better for all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Distance to goal `i` (0-based).
    Goal(usize),
    /// Frechet distance to the demonstration.
    Frechet,
    /// Final error (distance between the ends of reproduction and demonstration).
    FinalError,
    /// 1 for a failed configuration, 0 for a success (so that lower is better).
    Failure,
}

impl Metric {
    /// The metric's value for one outcome (infinity for a goal index the task does not have).
    pub fn of(self, o: &Outcome) -> f64 {
        match self {
            Metric::Goal(i) => o.goal_distances.get(i).copied().unwrap_or(f64::INFINITY),
            Metric::Frechet => o.frechet,
            Metric::FinalError => o.final_error,
            Metric::Failure => f64::from(u8::from(!o.success)),
        }
    }

    /// The metric's values over a set of outcomes.
    pub fn values(self, outcomes: &[Outcome]) -> Vec<f64> {
        outcomes.iter().map(|o| self.of(o)).collect()
    }

    /// Mean over a set of outcomes (NaN for none).
    pub fn mean(self, outcomes: &[Outcome]) -> f64 {
        mean(&self.values(outcomes))
    }
}

fn mean(values: &[f64]) -> f64 {
    if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 }
}

/// Averages over a set of configurations.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Number of configurations.
    pub configurations: usize,
    /// Share of configurations with every goal reached in order.
    pub success_rate: f64,
    /// Mean distance to each goal.
    pub goal_distances: Vec<f64>,
    /// Mean Frechet distance.
    pub frechet: f64,
    /// Mean final error.
    pub final_error: f64,
}

/// Average `outcomes` (all scored on the same task).
pub fn summarise(outcomes: &[Outcome]) -> Summary {
    let goals = outcomes.first().map_or(0, |o| o.goal_distances.len());
    Summary {
        configurations: outcomes.len(),
        success_rate: 1.0 - Metric::Failure.mean(outcomes),
        goal_distances: (0..goals).map(|i| Metric::Goal(i).mean(outcomes)).collect(),
        frechet: Metric::Frechet.mean(outcomes),
        final_error: Metric::FinalError.mean(outcomes),
    }
}

/// Is `metric` significantly lower for `a` than for `b`? One-sided Mann-Whitney U of `a`
/// against `b` (`p_less`); the test is exact for small samples without ties.
pub fn compare(a: &[Outcome], b: &[Outcome], metric: Metric) -> MannWhitney {
    mann_whitney_u(&metric.values(a), &metric.values(b))
}

/// True when `metric` is significantly lower for `a` than for `b` at [`SIGNIFICANCE`].
pub fn significantly_lower(a: &[Outcome], b: &[Outcome], metric: Metric) -> bool {
    compare(a, b, metric).p_less < SIGNIFICANCE
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Task, generate};

    #[test]
    fn demonstration_scores_as_a_success_with_zero_frechet() {
        let set = generate(Task::TwoFrame, 3, 2, 11).unwrap();
        for d in set.train.iter().chain(&set.test) {
            let o = score(&set, d, d.positions());
            assert!(o.success, "a demonstration reaches its own goals");
            assert_eq!(o.frechet, 0.0);
            let goals = set.world_goals(d.frames());
            for (dist, g) in o.goal_distances.iter().zip(&goals) {
                let direct = d.positions().iter().map(|p| (p - g).norm()).fold(f64::MAX, f64::min);
                assert_eq!(*dist, direct);
            }
            assert_eq!(o.final_error, 0.0);
            // A path that stops short of the demonstration's end: its final error is the gap.
            let short = &d.positions()[..d.len() / 2];
            let gap = (short.last().unwrap() - d.positions().last().unwrap()).norm();
            assert!(gap > 0.0);
            assert_eq!(score(&set, d, short).final_error, gap);
        }
    }

    #[test]
    fn empty_path_fails_everything() {
        let set = generate(Task::TwoFrame, 1, 0, 3).unwrap();
        let o = score(&set, &set.train[0], &[]);
        assert!(!o.success);
        assert!(o.frechet.is_infinite() && o.final_error.is_infinite());
        assert!(o.goal_distances.iter().all(|d| d.is_infinite()));
    }

    fn outcome(g: f64, success: bool) -> Outcome {
        Outcome { goal_distances: vec![g, 2.0 * g], frechet: 3.0 * g, success, final_error: g }
    }

    #[test]
    fn summary_averages_each_metric() {
        let os = [outcome(1.0, true), outcome(3.0, false), outcome(2.0, true), outcome(6.0, true)];
        let s = summarise(&os);
        assert_eq!(s.configurations, 4);
        assert_eq!(s.success_rate, 0.75);
        assert_eq!(s.goal_distances, vec![3.0, 6.0]);
        assert_eq!(s.frechet, 9.0);
        assert_eq!(s.final_error, 3.0);
        assert!(summarise(&[]).frechet.is_nan());
    }

    #[test]
    fn comparison_is_one_sided() {
        // Every value of `low` is below every value of `high`: exact p = 1 / C(10, 5).
        let low: Vec<_> = (0..5).map(|i| outcome(f64::from(i), true)).collect();
        let high: Vec<_> = (10..15).map(|i| outcome(f64::from(i), true)).collect();
        let r = compare(&low, &high, Metric::Goal(1));
        assert!(r.exact && (r.p_less - 1.0 / 252.0).abs() < 1e-15);
        assert!(significantly_lower(&low, &high, Metric::Frechet));
        assert!(!significantly_lower(&high, &low, Metric::Frechet));
        // Identical success everywhere: all ties, no evidence either way.
        assert!(!significantly_lower(&low, &high, Metric::Failure));
    }
}
