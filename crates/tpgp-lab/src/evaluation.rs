//! Scoring reproductions the way the paper's section V does, and comparing two methods.
//!
//! One [`Outcome`] per frame configuration: the order-free distance to each goal, the Frechet
//! distance to that configuration's demonstration, whether the goals were reached in order and
//! the final error (how far the reproduction ends from where the demonstration ends). [`Summary`] averages them; [`compare`] asks, metric by
//! metric, whether one method's values are significantly lower than another's (one-sided
//! Mann-Whitney U, as the paper's bold entries).

use nalgebra::Vector3;

use crate::baseline::{BaselineError, TpGmm};
use crate::synth::{MovingConfiguration, TaskSet};
use tpgp_core::demo::Demonstration;
use tpgp_core::geometry::Pose;
use tpgp_core::metrics::{
    MannWhitney, final_error, frechet, goal_distances, mann_whitney_u, moving_goal_distances,
    ordered_success_moving,
};
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutError, RolloutOptions, Trajectory, rollout_moving};

/// Significance level of the paper's tables.
pub const SIGNIFICANCE: f64 = 0.05;

/// How often TPGMM-LQR re-plans over one skill on the moving set ([`tpgmm_moving`]): every 2 %
/// of the skill (TPGP, with its default phi grid of 100, reads the poses every 1 %). Each
/// re-plan redoes the GMR and the Riccati pass over the rest of the horizon, so the cost grows
/// with the rate. The frame comes to rest at [`crate::synth::MOTION_END`] and later re-plans see
/// its final pose exactly, so more re-plans change nothing measurable (docs/defaults.md).
pub const TPGMM_REPLANS: usize = 50;

/// Roll a TPGP model out on a configuration of the moving set. Returns the trajectory and the
/// normalised time of each of its rows.
///
/// The clock: tick `k` (row `k`) is at time `k c_phi`, phi's nominal advance per step, so the
/// nominal skill takes `1 / c_phi` ticks. Each step gets the frame poses of its own tick only
/// ([`rollout_moving`]), and the rollout runs at least the nominal number of ticks, phi held
/// at 1 once it gets there, so it is still running when the frame comes to rest (at
/// [`crate::synth::MOTION_END`] < 1). Default [`RolloutOptions`], as on the static sets.
pub fn tpgp_moving(
    model: &Model,
    config: &MovingConfiguration,
) -> Result<(Trajectory, Vec<f64>), RolloutError> {
    let c_phi = model.c_phi();
    let frames_at =
        |tick: usize, poses: &mut [Pose]| config.write_frames_at(tick as f64 * c_phi, poses);
    // A non-finite or non-positive c_phi is refused by the policy's validation; 0 ticks then.
    let nominal = if c_phi > 0.0 { (1.0 / c_phi).round() as usize } else { 0 };
    let traj =
        rollout_moving(model, &config.start(), frames_at, nominal, &RolloutOptions::default())?;
    let times = (0..traj.positions.len()).map(|k| k as f64 * c_phi).collect();
    Ok((traj, times))
}

/// Reproduce a configuration of the moving set with TPGMM-LQR by receding horizon
/// ([`TpGmm::reproduce_moving`]), re-planning `replans` times over the skill (at least every
/// tick). Returns the positions and the normalised time of each.
///
/// The clock: tick `i` of the model's `steps` is at time `i / (steps - 1)`, the progress the
/// GMR is conditioned on, so the reproduction ends at the skill's nominal end, after the frame
/// has come to rest.
pub fn tpgmm_moving(
    gmm: &TpGmm,
    config: &MovingConfiguration,
    replans: usize,
) -> Result<(Vec<Vector3<f64>>, Vec<f64>), BaselineError> {
    let last = gmm.steps().saturating_sub(1).max(1);
    let frames_at =
        |i: usize, poses: &mut [Pose]| config.write_frames_at(i as f64 / last as f64, poses);
    let every = last.div_ceil(replans.max(1)).max(1);
    let positions = gmm.reproduce_moving(&config.start(), frames_at, every)?;
    let times = (0..positions.len()).map(|i| i as f64 / last as f64).collect();
    Ok((positions, times))
}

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
pub fn score<T>(set: &TaskSet<T>, demo: &Demonstration, path: &[Vector3<f64>]) -> Outcome {
    let goals = set.world_goals(demo.frames());
    Outcome {
        goal_distances: goal_distances(path, &goals),
        frechet: frechet(path, demo.positions()),
        success: tpgp_core::metrics::ordered_success(path, &goals, set.tolerance),
        final_error: demo.positions().last().map_or(f64::INFINITY, |g| final_error(path, g)),
    }
}

/// Score `path` on a configuration of the moving set; `times[i]` is the normalised time
/// ([`crate::synth::FrameMotion`]) of `path[i]`, by the reproducing method's own clock.
///
/// A goal attached to the moving frame is judged where the frame is at the time:
/// - goal distance: `min_i |path[i] - goal(times[i])|`, the distance at the instant the
///   reproduction came closest to the goal as it then was;
/// - success: every goal reached within the tolerance in order, goal `j` counting as reached
///   at sample `i` when `|path[i] - goal_j(times[i])| <= tolerance`
///   ([`tpgp_core::metrics::ordered_success_moving`]);
/// - final error: distance from the path's last point to where the configuration's
///   demonstration ends, which was recorded with the frame at its final pose (where it rests
///   once the motion is over; both methods run past the end of the motion);
/// - Frechet: against that demonstration (a reference for the shape only).
///
/// Goals on frames that do not move score as in [`score`]. A path whose `times` do not match
/// it in length, or an empty one, scores infinitely far from everything.
pub fn score_moving(
    set: &TaskSet,
    config: &MovingConfiguration,
    path: &[Vector3<f64>],
    times: &[f64],
) -> Outcome {
    let demo = &config.demonstration;
    if times.len() != path.len() {
        return score(set, demo, &[]);
    }
    let mut poses = config.final_frames().to_vec();
    let mut tracks = vec![Vec::with_capacity(path.len()); set.goals.len()];
    for t in times {
        config.write_frames_at(*t, &mut poses);
        for (track, goal) in tracks.iter_mut().zip(&set.goals) {
            track.push(
                poses
                    .get(goal.frame)
                    .map_or(Vector3::repeat(f64::INFINITY), |f| f.point_to_world(&goal.local)),
            );
        }
    }
    Outcome {
        goal_distances: moving_goal_distances(path, &tracks),
        frechet: frechet(path, demo.positions()),
        success: ordered_success_moving(path, &tracks, set.tolerance),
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

/// One line for a terminal: success rate, mean goal distances and Frechet, and each failed
/// configuration's index with its goal distances.
pub fn describe(outcomes: &[Outcome]) -> String {
    let s = summarise(outcomes);
    let round = |v: &[f64], k: f64| v.iter().map(|x| (x * k).round() / k).collect::<Vec<_>>();
    let fails: Vec<String> = outcomes
        .iter()
        .enumerate()
        .filter(|(_, o)| !o.success)
        .map(|(i, o)| format!("{i}:{:?}", round(&o.goal_distances, 100.0)))
        .collect();
    format!(
        "success={:.2} goal_dist={:?} frechet={:.3} fails={}",
        s.success_rate,
        round(&s.goal_distances, 1000.0),
        s.frechet,
        fails.join(" ")
    )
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
    fn moving_frame_is_scored_where_it_is_at_the_time() {
        use crate::synth::{FrameMotion, MovingConfiguration};
        let p = |x: f64, y: f64| Vector3::new(x, y, 0.0);
        // Goals: the origins of frame 1 (at rest at (0, 5)) and frame 2, which slides from
        // (10, 0) to (10, 8) over times 0 to 0.8 (so it is at (10, 4) at time 0.4).
        let set = generate(Task::TwoFrame, 1, 0, 3).unwrap();
        let first = Pose::planar(0.0, 5.0, 0.0).unwrap();
        let initial = Pose::planar(10.0, 0.0, 0.0).unwrap();
        let motion =
            FrameMotion { frame: 1, initial, translation: p(0.0, 8.0), yaw: 0.5, end: 0.8 };
        let demonstration = Demonstration::uniform(
            2,
            0.1,
            vec![p(0.0, 0.0), p(0.0, 2.5), p(0.0, 5.0), p(5.0, 6.5), p(10.0, 8.0)],
            vec![first, motion.final_pose()],
        )
        .unwrap();
        let config = MovingConfiguration { demonstration, motion };
        let times = [0.0, 0.2, 0.4, 1.0];
        // Meets the moving frame at time 0.4, where it then is, and ends elsewhere.
        let path = [p(0.0, 0.0), p(0.0, 5.0), p(10.0, 4.0), p(5.0, 5.0)];
        let o = score_moving(&set, &config, &path, &times);
        assert!(o.success);
        assert!(o.goal_distances[0] == 0.0 && o.goal_distances[1] < 1e-12, "{o:?}");
        assert!((o.final_error - 34f64.sqrt()).abs() < 1e-12, "to (10, 8), where it rests");
        // Scored as if the frames had been at rest where they end, the same path misses frame 2
        // by 4 (and as if at rest where they started, by 4 too).
        let at_end = score(&set, &config.demonstration, &path);
        assert!(!at_end.success && (at_end.goal_distances[1] - 4.0).abs() < 1e-12);
        // Being where the frame will rest, too early (time 0.4, the frame is at (10, 4)), and
        // leaving before it arrives, is no success: the closest it came was 4.
        let early = [p(0.0, 0.0), p(0.0, 5.0), p(10.0, 8.0), p(5.0, 5.0)];
        let o = score_moving(&set, &config, &early, &times);
        assert!(!o.success && (o.goal_distances[1] - 4.0).abs() < 1e-12, "{o:?}");
        // Waiting there until it arrives is: at time 1.0 the frame rests at (10, 8).
        let wait = [p(0.0, 0.0), p(0.0, 5.0), p(10.0, 8.0), p(10.0, 8.0)];
        let o = score_moving(&set, &config, &wait, &times);
        assert!(o.success && o.final_error == 0.0, "{o:?}");
        // Times that do not match the path: nothing to judge it by.
        let o = score_moving(&set, &config, &path, &times[..3]);
        assert!(!o.success && o.final_error.is_infinite());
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
