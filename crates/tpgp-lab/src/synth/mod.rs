//! Seeded synthetic demonstration sets for the paper's tasks (section V, and the pick-and-place
//! task of section VI).
//!
//! The paper's planar demonstrations were drawn with a mouse. These imitate that: each
//! movement is a curved path (a quadratic Bezier whose chord is bowed sideways by 10-25 % of its
//! length), travelled with a smooth bell-shaped speed profile (minimum jerk, mildly skewed) over
//! a random duration, with small smooth tremor (about 1 % of the segment length, zero at the
//! segment's ends) and a short dwell at each goal. The recording rate is drawn per
//! demonstration in 50-100 Hz and the times are uniform at that rate.
//!
//! Everything is drawn from a `ChaCha8Rng`: [`generate`] gives every demonstration its own
//! ChaCha stream of one seed (training demonstration `i` uses stream `2 i`, test configuration
//! `j` stream `2 j + 1`), so the same seed gives the same set, the training and test streams
//! never overlap, and asking for more demonstrations leaves the first ones unchanged.
//!
//! ```
//! use tpgp_lab::synth::{Task, generate};
//! let set = generate(Task::TwoFrame, 10, 20, 42).unwrap();
//! assert_eq!((set.train.len(), set.test.len()), (10, 20));
//! let goals = set.world_goals(set.train[0].frames());
//! assert!(tpgp_core::metrics::ordered_success(set.train[0].positions(), &goals, set.tolerance));
//! ```

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use tpgp_core::demo::{DemoError, Demonstration};
use tpgp_core::geometry::Pose;

mod motion;
mod moving;
mod shift;

pub(crate) use shift::random_unit;

use motion::*;
pub use moving::*;
pub use shift::*;

/// Planar tasks: frame origins are drawn in `[-FRAME_BOUND, FRAME_BOUND]^2`.
pub const FRAME_BOUND: f64 = 10.0;
/// Planar tasks: least distance between two frame origins, and between a frame and the start.
pub const MIN_FRAME_SPACING: f64 = 4.0;
/// Planar tasks: success tolerance (distance to a goal), in the drawing's units.
pub const PLANAR_TOLERANCE: f64 = 0.5;
/// Pick-and-place: success tolerance in metres.
pub const PICK_PLACE_TOLERANCE: f64 = 0.02;
/// Pick-and-place: the fixed home point every demonstration starts from (metres).
pub const PICK_PLACE_HOME: [f64; 3] = [0.35, 0.0, 0.45];
/// Pick-and-place: centre of the square table area the frames are drawn in (metres).
pub const TABLE_CENTRE: [f64; 2] = [0.6, 0.0];
/// Pick-and-place: side of that square (metres).
pub const TABLE_SIDE: f64 = 0.8;
/// Pick-and-place: frame origins lie at heights in `[0, TABLE_MAX_HEIGHT]` (metres).
pub const TABLE_MAX_HEIGHT: f64 = 0.1;
/// Pick-and-place: least horizontal distance between the object and the place frame (metres).
pub const MIN_TABLE_SPACING: f64 = 0.25;
/// Pick-and-place: height of the pre-grasp / pre-place point above a frame (metres).
pub const APPROACH_HEIGHT: f64 = 0.1;
/// Letter task: radius of the G's bowl (the letter is about `2 LETTER_RADIUS` = 3 units tall).
pub const LETTER_RADIUS: f64 = 1.5;
/// Irrelevant-frame task: no demonstration comes closer than this to the irrelevant frame.
pub const IRRELEVANT_CLEARANCE: f64 = 2.5;

/// The demonstrated skills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Reach frame 1's origin, then frame 2's (the paper's running example, Fig. 1).
    TwoFrame,
    /// Reach frames 1, 2 and 3 in order (section V-C).
    ThreeFrame,
    /// As [`Task::TwoFrame`] plus a third frame that no demonstration visits (Fig. 7).
    TwoFrameIrrelevant,
    /// Reach frame 1, then write an upper-case G centred on frame 2 (Fig. 8).
    Letter,
    /// 3D pick and place with gripper and orientation channels (section VI).
    PickPlace,
}

impl Task {
    /// Every task, in declaration order.
    pub const ALL: [Task; 5] =
        [Task::TwoFrame, Task::ThreeFrame, Task::TwoFrameIrrelevant, Task::Letter, Task::PickPlace];

    /// The name used on the command line and in files (`two_frame`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Task::TwoFrame => "two_frame",
            Task::ThreeFrame => "three_frame",
            Task::TwoFrameIrrelevant => "two_frame_irrelevant",
            Task::Letter => "letter",
            Task::PickPlace => "pick_place",
        }
    }

    /// Spatial dimension of the task's demonstrations.
    pub fn dim(self) -> usize {
        if self == Task::PickPlace { 3 } else { 2 }
    }

    /// Names of the task frames, in the order of [`Demonstration::frames`].
    pub fn frame_names(self) -> &'static [&'static str] {
        match self {
            Task::TwoFrame | Task::Letter => &["frame1", "frame2"],
            Task::ThreeFrame | Task::TwoFrameIrrelevant => &["frame1", "frame2", "frame3"],
            Task::PickPlace => &["object", "place"],
        }
    }

    /// Number of task frames.
    pub fn frame_count(self) -> usize {
        self.frame_names().len()
    }

    /// The points that must be reached, in order.
    pub fn goals(self) -> Vec<Goal> {
        let origin = |frame| Goal { frame, local: Vector3::zeros() };
        match self {
            Task::ThreeFrame => vec![origin(0), origin(1), origin(2)],
            _ => vec![origin(0), origin(1)],
        }
    }

    /// Distance within which a goal counts as reached.
    pub fn tolerance(self) -> f64 {
        if self == Task::PickPlace { PICK_PLACE_TOLERANCE } else { PLANAR_TOLERANCE }
    }

    /// Where every demonstration of the task starts.
    pub fn start(self) -> Vector3<f64> {
        if self == Task::PickPlace { Vector3::from(PICK_PLACE_HOME) } else { Vector3::zeros() }
    }
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Task {
    type Err = SynthError;

    /// Parses the names of [`Task::name`]; `-` is accepted for `_`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let wanted = s.trim().replace('-', "_");
        Task::ALL
            .into_iter()
            .find(|t| t.name() == wanted)
            .ok_or_else(|| SynthError::UnknownTask(s.to_string()))
    }
}

/// What went wrong building a synthetic demonstration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SynthError {
    /// The task name is not one of [`Task::ALL`].
    #[error(
        "unknown task {0:?}; expected one of two_frame, three_frame, two_frame_irrelevant, letter, pick_place"
    )]
    UnknownTask(String),
    /// The number of frames does not match the task.
    #[error("task {task} needs {expected} frames, got {got}")]
    WrongFrameCount {
        /// The task.
        task: Task,
        /// Frames given.
        got: usize,
        /// Frames the task has.
        expected: usize,
    },
    /// A frame pose has a NaN or infinite component.
    #[error("task {task}: frame {frame} has a non-finite pose")]
    NonFiniteFrame {
        /// The task.
        task: Task,
        /// Index of the frame.
        frame: usize,
    },
    /// A planar task was given a frame that is not planar (z = 0, rotation about z only).
    #[error("task {task} is planar but frame {frame} is not a planar (yaw-only, z = 0) pose")]
    NotPlanar {
        /// The task.
        task: Task,
        /// Index of the frame.
        frame: usize,
    },
    /// A start position with a NaN or infinite component, or off the plane of a planar task.
    #[error("task {task}: the start must be finite (and have z = 0 for a planar task)")]
    BadStart {
        /// The task.
        task: Task,
    },
    /// The out-of-distribution shift does not exist for this task.
    #[error("task {task}: no {shift} shift: {why}")]
    ShiftNotApplicable {
        /// The task.
        task: Task,
        /// The shift asked for.
        shift: Shift,
        /// Why it does not apply.
        why: &'static str,
    },
    /// [`Shift::Moving`] has a frame that moves during the rollout, which a list of static
    /// demonstrations cannot describe.
    #[error("task {task}: the moving set's frame moves during the rollout; use generate_moving")]
    MovingShift {
        /// The task.
        task: Task,
    },
    /// The generated samples failed demonstration validation (a bug, reported not hidden).
    #[error("generated demonstration is invalid: {0}")]
    Demo(#[from] DemoError),
}

/// A point, in a frame's coordinates, that the skill must reach (goals are reached in order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Index of the frame the point is attached to.
    pub frame: usize,
    /// The point in that frame's coordinates.
    pub local: Vector3<f64>,
}

/// A generated demonstration set: training demonstrations plus held-out test configurations,
/// each test configuration with its own demonstration (the reference for the Frechet metric).
/// `T` names what was generated: a synthetic [`Task`] or an [`crate::approach::Scene`].
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSet<T = Task> {
    /// The task.
    pub task: T,
    /// Spatial dimension (2 or 3).
    pub dim: usize,
    /// Names of the frames, in the order of each demonstration's frames.
    pub frame_names: Vec<String>,
    /// Goals, in the order they must be reached.
    pub goals: Vec<Goal>,
    /// Distance within which a goal counts as reached.
    pub tolerance: f64,
    /// Training demonstrations.
    pub train: Vec<Demonstration>,
    /// Held-out test configurations, one demonstration each.
    pub test: Vec<Demonstration>,
}

impl<T> TaskSet<T> {
    /// The goals in world coordinates for a configuration of the frames.
    ///
    /// A goal whose frame is missing from `frames` comes back at infinity, so distance metrics
    /// report it as never reached instead of quietly dropping it.
    pub fn world_goals(&self, frames: &[Pose]) -> Vec<Vector3<f64>> {
        self.goals
            .iter()
            .map(|g| {
                frames
                    .get(g.frame)
                    .map_or(Vector3::repeat(f64::INFINITY), |f| f.point_to_world(&g.local))
            })
            .collect()
    }
}

/// Generate `n_train` training demonstrations and `n_test` test configurations of `task`.
///
/// Deterministic in `seed` (see the module notes for the stream layout). The defaults used
/// elsewhere are 10 training demonstrations and 20 or more test configurations.
pub fn generate(
    task: Task,
    n_train: usize,
    n_test: usize,
    seed: u64,
) -> Result<TaskSet, SynthError> {
    let one = |stream: u64| -> Result<Demonstration, SynthError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let frames = random_frames(task, &mut rng);
        demonstrate(task, &frames, &mut rng)
    };
    let train = (0..n_train as u64).map(|i| one(2 * i)).collect::<Result<Vec<_>, _>>()?;
    let test = (0..n_test as u64).map(|j| one(2 * j + 1)).collect::<Result<Vec<_>, _>>()?;
    Ok(TaskSet {
        task,
        dim: task.dim(),
        frame_names: task.frame_names().iter().map(|s| s.to_string()).collect(),
        goals: task.goals(),
        tolerance: task.tolerance(),
        train,
        test,
    })
}

/// A random configuration of the task's frames.
///
/// Planar tasks: origins uniform in `[-10, 10]^2`, at least [`MIN_FRAME_SPACING`] from each
/// other and from the start, yaw uniform in `[-pi, pi)`. The irrelevant frame of
/// [`Task::TwoFrameIrrelevant`] is also kept 3.5 units off the straight start -> frame 1 ->
/// frame 2 route, so the curved demonstrations can pass it at [`IRRELEVANT_CLEARANCE`].
/// Pick-and-place: origins in the [`TABLE_SIDE`] square around [`TABLE_CENTRE`] at heights in
/// `[0, TABLE_MAX_HEIGHT]`, at least [`MIN_TABLE_SPACING`] apart horizontally, yaw-only.
pub fn random_frames(task: Task, rng: &mut impl Rng) -> Vec<Pose> {
    match task {
        Task::PickPlace => table_frames(rng),
        Task::TwoFrameIrrelevant => loop {
            let mut origins = planar_origins(rng, 2);
            let start = Vector3::zeros();
            let (a, b) = (origins[0], origins[1]);
            let third = (0..200).map(|_| uniform_planar(rng)).find(|p| {
                [start, a, b].iter().all(|q| (p - q).norm() >= MIN_FRAME_SPACING)
                    && segment_distance(p, &start, &a) >= 3.5
                    && segment_distance(p, &a, &b) >= 3.5
            });
            if let Some(p) = third {
                origins.push(p);
                break origins.into_iter().map(|o| planar_pose(o, random_yaw(rng))).collect();
            }
        },
        _ => planar_origins(rng, task.frame_count())
            .into_iter()
            .map(|o| planar_pose(o, random_yaw(rng)))
            .collect(),
    }
}

/// One human-like demonstration of `task` for the given frame configuration.
///
/// For [`Task::TwoFrameIrrelevant`] the path is redrawn (up to 50 times) until it stays
/// [`IRRELEVANT_CLEARANCE`] away from the third frame; with frames from [`random_frames`] that
/// always succeeds, while for a third frame placed on the route the last draw is returned.
pub fn demonstrate(
    task: Task,
    frames: &[Pose],
    rng: &mut impl Rng,
) -> Result<Demonstration, SynthError> {
    demonstrate_from(task, task.start(), frames, rng)
}

/// [`demonstrate`] from another start than the task's fixed one (the perturbed-start
/// out-of-distribution set).
pub fn demonstrate_from(
    task: Task,
    start: Vector3<f64>,
    frames: &[Pose],
    rng: &mut impl Rng,
) -> Result<Demonstration, SynthError> {
    check_frames(task, frames)?;
    if !start.iter().all(|v| v.is_finite()) || (task.dim() == 2 && start.z != 0.0) {
        return Err(SynthError::BadStart { task });
    }
    let rate = rng.random_range(50.0..=100.0);
    let dt = 1.0 / rate;
    let rec = match task {
        Task::TwoFrame | Task::ThreeFrame => visit_origins(rng, dt, start, frames),
        Task::TwoFrameIrrelevant => {
            let visited = &frames[..2];
            let avoid = frames[2].translation;
            let mut rec = visit_origins(rng, dt, start, visited);
            for _ in 0..50 {
                let closest =
                    rec.positions.iter().map(|p| (p - avoid).norm()).fold(f64::MAX, f64::min);
                if closest >= IRRELEVANT_CLEARANCE {
                    break;
                }
                rec = visit_origins(rng, dt, start, visited);
            }
            rec
        }
        Task::Letter => letter(rng, dt, start, frames),
        Task::PickPlace => pick_place(rng, dt, start, frames),
    };
    let Recorder { times, positions, yaws, gripper, .. } = rec;
    let demo = Demonstration::new(task.dim(), times, positions, frames.to_vec())?;
    if task == Task::PickPlace {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        let orientations = yaws
            .iter()
            .map(|y| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), *y) * down)
            .collect();
        Ok(demo.with_orientations(orientations)?.with_gripper(gripper)?)
    } else {
        Ok(demo)
    }
}

/// The noise-free G in frame-2 coordinates: bowl, vertical stroke, bar ending at the origin.
///
/// What [`Task::Letter`] demonstrations trace, up to tremor and the landing offset.
pub fn letter_outline() -> Vec<Vector3<f64>> {
    let strokes = letter_strokes();
    let mut out = vec![strokes[0].at(0.0)];
    for s in &strokes {
        let n = (s.length() / 0.05).ceil().max(1.0) as usize;
        out.extend((1..=n).map(|i| s.at(i as f64 / n as f64)));
    }
    out
}

fn check_frames(task: Task, frames: &[Pose]) -> Result<(), SynthError> {
    let expected = task.frame_count();
    if frames.len() != expected {
        return Err(SynthError::WrongFrameCount { task, got: frames.len(), expected });
    }
    for (frame, f) in frames.iter().enumerate() {
        if f.translation.iter().chain(f.rotation.coords.iter()).any(|v| !v.is_finite()) {
            return Err(SynthError::NonFiniteFrame { task, frame });
        }
        if task.dim() == 2 && !f.is_planar(1e-9) {
            return Err(SynthError::NotPlanar { task, frame });
        }
    }
    Ok(())
}

fn random_yaw(rng: &mut impl Rng) -> f64 {
    rng.random_range(-PI..PI)
}

fn planar_pose(origin: Vector3<f64>, yaw: f64) -> Pose {
    Pose { translation: origin, rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) }
}

fn uniform_planar(rng: &mut impl Rng) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-FRAME_BOUND..=FRAME_BOUND),
        rng.random_range(-FRAME_BOUND..=FRAME_BOUND),
        0.0,
    )
}

/// `count` origins by rejection; restarts from scratch if a draw gets boxed in.
fn planar_origins(rng: &mut impl Rng, count: usize) -> Vec<Vector3<f64>> {
    'restart: loop {
        let mut placed = vec![Vector3::zeros()];
        for _ in 0..count {
            let found = (0..1000)
                .map(|_| uniform_planar(rng))
                .find(|p| placed.iter().all(|q| (p - q).norm() >= MIN_FRAME_SPACING));
            match found {
                Some(p) => placed.push(p),
                None => continue 'restart,
            }
        }
        placed.remove(0);
        return placed;
    }
}

fn table_frames(rng: &mut impl Rng) -> Vec<Pose> {
    let half = TABLE_SIDE / 2.0;
    let draw = |rng: &mut dyn rand::RngCore| {
        Vector3::new(
            TABLE_CENTRE[0] + rng.random_range(-half..=half),
            TABLE_CENTRE[1] + rng.random_range(-half..=half),
            rng.random_range(0.0..=TABLE_MAX_HEIGHT),
        )
    };
    let object = draw(rng);
    let place = loop {
        let p = draw(rng);
        if (p - object).xy().norm() >= MIN_TABLE_SPACING {
            break p;
        }
    };
    vec![planar_pose(object, random_yaw(rng)), planar_pose(place, random_yaw(rng))]
}

/// Distance from `p` to the segment `a`-`b`.
pub(crate) fn segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}
