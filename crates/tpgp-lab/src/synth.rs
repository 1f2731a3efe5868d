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
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSet {
    /// The task.
    pub task: Task,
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

impl TaskSet {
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

/// Out-of-distribution test configurations: each moves one property of the configuration
/// outside the range [`random_frames`] and the fixed start give the training demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shift {
    /// Frames farther out: planar origins at 15-20 units from the start (training origins lie
    /// in the `[-10, 10]^2` box, at most 14.2 away); pick-and-place origins 0.1-0.3 m outside
    /// the table square.
    Far,
    /// Frames closer together than training allows: planar origins 1.5-3.5 units from the
    /// previous one (training keeps 4 apart); pick-and-place 0.08-0.2 m apart horizontally
    /// (training keeps 0.25).
    Close,
    /// The start moved away from the fixed training start: 2-4 units (planar) or 8-15 cm
    /// (pick-and-place) in a random direction; frames as in training.
    Start,
    /// Frames tilted out of the training rotations. Pick-and-place only (training frames turn
    /// about the vertical alone; here they also tilt by 15-30 degrees about a horizontal axis).
    /// Planar training frames already take every yaw, so no planar rotation lies outside.
    Rotated,
    /// The frame of the task's last goal moves during the rollout (every task; see
    /// [`generate_moving`] and [`FrameMotion`]): from an in-distribution pose it travels 3-5
    /// units (planar) or 0.15-0.25 m (pick-and-place, on the table) in a straight line at
    /// constant speed while turning 20-45 degrees about the vertical at a constant rate, over
    /// the first [`MOTION_END`] of the skill's nominal duration, and then rests. Training
    /// frames never move. Not produced by [`generate_shifted`]: the configuration needs the
    /// motion beside its demonstration.
    Moving,
}

impl Shift {
    /// Every shift, in declaration order.
    pub const ALL: [Shift; 5] =
        [Shift::Far, Shift::Close, Shift::Start, Shift::Rotated, Shift::Moving];

    /// Name used in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Shift::Far => "far",
            Shift::Close => "close",
            Shift::Start => "start",
            Shift::Rotated => "rotated",
            Shift::Moving => "moving",
        }
    }

    /// Whether `task` has this shift.
    pub fn applies_to(self, task: Task) -> bool {
        self != Shift::Rotated || task == Task::PickPlace
    }

    /// Whether the configurations' frames move during the rollout (then they come from
    /// [`generate_moving`], not [`generate_shifted`]).
    pub fn is_moving(self) -> bool {
        self == Shift::Moving
    }

    fn index(self) -> u64 {
        Shift::ALL.iter().position(|s| *s == self).unwrap_or(0) as u64
    }
}

impl fmt::Display for Shift {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `n` out-of-distribution configurations of `task` under `shift`, each with its own
/// demonstration (the Frechet reference), deterministic in `seed`.
///
/// Configuration `j` of shift `s` uses ChaCha stream `2^32 (s + 1) + j`, far from the
/// training and test streams of [`generate`], so the sets never share draws.
/// [`Shift::Moving`] is refused ([`SynthError::MovingShift`]): use [`generate_moving`].
pub fn generate_shifted(
    task: Task,
    shift: Shift,
    n: usize,
    seed: u64,
) -> Result<Vec<Demonstration>, SynthError> {
    if shift.is_moving() {
        return Err(SynthError::MovingShift { task });
    }
    if !shift.applies_to(task) {
        return Err(SynthError::ShiftNotApplicable {
            task,
            shift,
            why: "training frames already take every yaw",
        });
    }
    (0..n as u64)
        .map(|j| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((shift.index() + 1) << 32 | j);
            let (start, frames) = shifted_configuration(task, shift, &mut rng);
            demonstrate_from(task, start, &frames, &mut rng)
        })
        .collect()
}

/// Start and frames of one shifted configuration.
fn shifted_configuration(
    task: Task,
    shift: Shift,
    rng: &mut impl Rng,
) -> (Vector3<f64>, Vec<Pose>) {
    let start = task.start();
    match (task, shift) {
        (_, Shift::Start) => {
            let (lo, hi) = if task == Task::PickPlace { (0.08, 0.15) } else { (2.0, 4.0) };
            let dir = if task == Task::PickPlace {
                random_unit(rng)
            } else {
                let a = rng.random_range(-PI..PI);
                Vector3::new(a.cos(), a.sin(), 0.0)
            };
            (start + dir * rng.random_range(lo..=hi), random_frames(task, rng))
        }
        (Task::PickPlace, Shift::Far) => {
            let object = off_table(rng);
            let place = loop {
                let p = off_table(rng);
                if (p - object).xy().norm() >= MIN_TABLE_SPACING {
                    break p;
                }
            };
            (start, vec![planar_pose(object, random_yaw(rng)), planar_pose(place, random_yaw(rng))])
        }
        (Task::PickPlace, Shift::Close) => {
            let mut frames = table_frames(rng);
            let a = rng.random_range(-PI..PI);
            let d = rng.random_range(0.08..=0.2);
            frames[1].translation =
                frames[0].translation + Vector3::new(d * a.cos(), d * a.sin(), 0.0);
            frames[1].translation.z = rng.random_range(0.0..=TABLE_MAX_HEIGHT);
            (start, frames)
        }
        (Task::PickPlace, Shift::Rotated) => {
            let mut frames = table_frames(rng);
            for f in &mut frames {
                let a = rng.random_range(-PI..PI);
                let axis = nalgebra::Unit::new_normalize(Vector3::new(a.cos(), a.sin(), 0.0));
                let tilt = rng.random_range(15f64.to_radians()..=30f64.to_radians());
                f.rotation = UnitQuaternion::from_axis_angle(&axis, tilt) * f.rotation;
            }
            (start, frames)
        }
        (_, Shift::Far | Shift::Close) => {
            let visited = if task == Task::TwoFrameIrrelevant { 2 } else { task.frame_count() };
            let mut origins = shifted_origins(rng, visited, shift);
            if task == Task::TwoFrameIrrelevant {
                // The irrelevant frame stays off the route, as in training.
                let (a, b) = (origins[0], origins[1]);
                let third = (0..10_000).map(|_| ring_point(rng, 4.0, 20.0)).find(|p| {
                    [start, a, b].iter().all(|q| (p - q).norm() >= MIN_FRAME_SPACING)
                        && segment_distance(p, &start, &a) >= 3.5
                        && segment_distance(p, &a, &b) >= 3.5
                });
                origins.push(third.unwrap_or(Vector3::new(0.0, -20.0, 0.0)));
            }
            (start, origins.into_iter().map(|o| planar_pose(o, random_yaw(rng))).collect())
        }
        // Refused by `generate_shifted`; static frames here keep the match total.
        (_, Shift::Rotated | Shift::Moving) => (start, random_frames(task, rng)),
    }
}

/// Planar origins for the far and close shifts.
fn shifted_origins(rng: &mut impl Rng, count: usize, shift: Shift) -> Vec<Vector3<f64>> {
    'restart: loop {
        let mut placed: Vec<Vector3<f64>> = Vec::with_capacity(count);
        for _ in 0..count {
            let prev = placed.last().copied().unwrap_or_else(Vector3::zeros);
            let found = (0..1000)
                .map(|_| match shift {
                    Shift::Far => ring_point(rng, 15.0, 20.0),
                    _ => prev + ring_point(rng, 1.5, 3.5),
                })
                .find(|p| {
                    let clear = if shift == Shift::Far { MIN_FRAME_SPACING } else { 1.5 };
                    std::iter::once(Vector3::zeros())
                        .chain(placed.iter().copied())
                        .all(|q| (p - q).norm() >= clear)
                });
            match found {
                Some(p) => placed.push(p),
                None => continue 'restart,
            }
        }
        return placed;
    }
}

/// A point at a uniform angle and a distance in `[lo, hi]` from the origin (planar).
fn ring_point(rng: &mut impl Rng, lo: f64, hi: f64) -> Vector3<f64> {
    let a = rng.random_range(-PI..PI);
    let r = rng.random_range(lo..=hi);
    Vector3::new(r * a.cos(), r * a.sin(), 0.0)
}

fn random_unit(rng: &mut impl Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

/// A table-height point 0.1-0.3 m outside the training square.
fn off_table(rng: &mut impl Rng) -> Vector3<f64> {
    let half = TABLE_SIDE / 2.0;
    loop {
        let out = half + 0.3;
        let (x, y) = (rng.random_range(-out..=out), rng.random_range(-out..=out));
        if x.abs().max(y.abs()) >= half + 0.1 {
            return Vector3::new(
                TABLE_CENTRE[0] + x,
                TABLE_CENTRE[1] + y,
                rng.random_range(0.0..=TABLE_MAX_HEIGHT),
            );
        }
    }
}

/// Moving set: the normalised time (share of the skill's nominal duration) at which the moving
/// frame comes to rest. It moves from time 0, so it is in motion for most of every segment,
/// and rests for the last fifth, when both methods are still running towards it.
pub const MOTION_END: f64 = 0.8;
/// Moving set, planar tasks: range of the distance the moving frame's origin travels (units).
/// At least 6 tolerances, so a reproduction that ignores the motion misses the goal.
pub const PLANAR_MOTION: [f64; 2] = [3.0, 5.0];
/// Moving set, pick-and-place: range of the distance the place frame travels (metres).
pub const PICK_PLACE_MOTION: [f64; 2] = [0.15, 0.25];
/// Moving set: range of the magnitude of the yaw the moving frame turns (degrees, either sign).
pub const YAW_DRIFT_DEGREES: [f64; 2] = [20.0, 45.0];

/// How one frame moves during a rollout, as a function of normalised time `tau`: 0 when the
/// skill starts, 1 at the end of its nominal duration (each method maps its own ticks to
/// `tau`; a rollout may run past 1).
///
/// Over `tau` in `[0, end]` the frame's origin travels `translation` at constant velocity
/// while the frame turns by `yaw` about the world vertical at a constant rate (turning about
/// its own origin); after `end` it rests at [`FrameMotion::final_pose`]. Before 0 it is at
/// `initial`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameMotion {
    /// Index of the moving frame (in the order of [`Demonstration::frames`]).
    pub frame: usize,
    /// Its pose at `tau = 0`.
    pub initial: Pose,
    /// World displacement of its origin from `tau = 0` to `end`.
    pub translation: Vector3<f64>,
    /// Rotation about the world z axis from `tau = 0` to `end` (radians).
    pub yaw: f64,
    /// Normalised time at which the motion ends ([`MOTION_END`] in the generated sets).
    pub end: f64,
}

impl FrameMotion {
    /// Share of the motion done at `tau` (0 to 1). A NaN `tau` stays NaN, so the pose it gives
    /// is rejected as non-finite downstream instead of being guessed.
    pub fn fraction(&self, tau: f64) -> f64 {
        if self.end > 0.0 {
            (tau / self.end).clamp(0.0, 1.0)
        } else if tau >= 0.0 {
            1.0
        } else if tau < 0.0 {
            0.0
        } else {
            f64::NAN
        }
    }

    /// The frame's pose at normalised time `tau`.
    pub fn pose_at(&self, tau: f64) -> Pose {
        let s = self.fraction(tau);
        Pose {
            translation: self.initial.translation + self.translation * s,
            rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw * s)
                * self.initial.rotation,
        }
    }

    /// Where the frame comes to rest.
    pub fn final_pose(&self) -> Pose {
        self.pose_at(f64::INFINITY)
    }
}

/// One configuration of the moving set: the start, the frames, and the motion of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingConfiguration {
    /// The demonstrator's path for the frames at rest where they end (the moving frame at its
    /// final pose), from the task's start. Its frames are the final poses; it is the reference
    /// for the final error (where the skill should come to rest once the frame has stopped) and
    /// the Frechet distance (a reference for the shape only: the demonstrator did not see the
    /// frame move).
    pub demonstration: Demonstration,
    /// How the moving frame gets there.
    pub motion: FrameMotion,
}

impl MovingConfiguration {
    /// Where the skill starts.
    pub fn start(&self) -> Vector3<f64> {
        self.demonstration.positions().first().copied().unwrap_or_else(Vector3::zeros)
    }

    /// The frame poses at the end of the motion.
    pub fn final_frames(&self) -> &[Pose] {
        self.demonstration.frames()
    }

    /// The frame poses at normalised time `tau`.
    pub fn frames_at(&self, tau: f64) -> Vec<Pose> {
        let mut out = self.final_frames().to_vec();
        self.write_frames_at(tau, &mut out);
        out
    }

    /// [`MovingConfiguration::frames_at`] into `out` without allocating (for a control loop);
    /// copies as many frames as both sides have.
    pub fn write_frames_at(&self, tau: f64, out: &mut [Pose]) {
        for (o, f) in out.iter_mut().zip(self.final_frames()) {
            *o = *f;
        }
        if let Some(o) = out.get_mut(self.motion.frame) {
            *o = self.motion.pose_at(tau);
        }
    }
}

/// `n` configurations of the moving set ([`Shift::Moving`]) of `task`, deterministic in `seed`.
///
/// The moving frame is the frame of the task's last goal (frame 2 of the two-frame, letter
/// and irrelevant-frame tasks, frame 3 of the three-frame task, the place frame of
/// pick-and-place); the other frames rest. The frames start at a configuration drawn as in
/// training ([`random_frames`]) and the motion ([`FrameMotion`]: distance in
/// [`PLANAR_MOTION`] or [`PICK_PLACE_MOTION`] in a uniform horizontal direction, yaw of
/// magnitude in [`YAW_DRIFT_DEGREES`] and random sign, ending at [`MOTION_END`]) is redrawn
/// until the moving frame keeps to the training rules all along its way (inside the training
/// area and spacing; for the irrelevant-frame task the irrelevant frame stays 3.5 off the
/// route), so only the motion lies outside training. Configuration `j` uses ChaCha stream
/// `2^32 (s + 1) + j` with `s` the index of [`Shift::Moving`] in [`Shift::ALL`], like the
/// static shifts of [`generate_shifted`].
pub fn generate_moving(
    task: Task,
    n: usize,
    seed: u64,
) -> Result<Vec<MovingConfiguration>, SynthError> {
    (0..n as u64)
        .map(|j| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((Shift::Moving.index() + 1) << 32 | j);
            let (mut frames, motion) = moving_configuration(task, &mut rng);
            frames[motion.frame] = motion.final_pose();
            let demonstration = demonstrate(task, &frames, &mut rng)?;
            Ok(MovingConfiguration { demonstration, motion })
        })
        .collect()
}

/// Frames at time 0 and the motion of the last goal's frame.
fn moving_configuration(task: Task, rng: &mut impl Rng) -> (Vec<Pose>, FrameMotion) {
    let frame = task.goals().last().map_or(0, |g| g.frame);
    let [lo, hi] = if task == Task::PickPlace { PICK_PLACE_MOTION } else { PLANAR_MOTION };
    let [ylo, yhi] = YAW_DRIFT_DEGREES;
    loop {
        let frames = random_frames(task, rng);
        let a = rng.random_range(-PI..PI);
        let d = rng.random_range(lo..=hi);
        let yaw = rng.random_range(ylo.to_radians()..=yhi.to_radians());
        let yaw = if rng.random_bool(0.5) { yaw } else { -yaw };
        let motion = FrameMotion {
            frame,
            initial: frames[frame],
            translation: Vector3::new(d * a.cos(), d * a.sin(), 0.0),
            yaw,
            end: MOTION_END,
        };
        if keeps_training_rules(task, &frames, &motion) {
            return (frames, motion);
        }
    }
}

/// Does the moving frame obey the rules of [`random_frames`] at 21 instants of its motion
/// (the path is straight, so this also bounds it in between to within 0.25 units / 1.25 cm)?
fn keeps_training_rules(task: Task, frames: &[Pose], motion: &FrameMotion) -> bool {
    let start = task.start();
    let others: Vec<Vector3<f64>> = frames
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != motion.frame)
        .map(|(_, f)| f.translation)
        .collect();
    (0..=20).all(|k| {
        let p = motion.pose_at(motion.end * f64::from(k) / 20.0).translation;
        if task == Task::PickPlace {
            let half = TABLE_SIDE / 2.0;
            let rel = p.xy() - nalgebra::Vector2::from(TABLE_CENTRE);
            rel.amax() <= half && others.iter().all(|q| (p - q).xy().norm() >= MIN_TABLE_SPACING)
        } else {
            let inside = p.x.abs() <= FRAME_BOUND && p.y.abs() <= FRAME_BOUND;
            let spaced = std::iter::once(start)
                .chain(others.iter().copied())
                .all(|q| (p - q).norm() >= MIN_FRAME_SPACING);
            let clear = task != Task::TwoFrameIrrelevant || {
                let (a, irrelevant) = (frames[0].translation, frames[2].translation);
                segment_distance(&irrelevant, &a, &p) >= 3.5
            };
            inside && spaced && clear
        }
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

fn segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// Samples at a fixed rate plus the auxiliary channels (used by pick-and-place only).
struct Recorder {
    dt: f64,
    dim: usize,
    times: Vec<f64>,
    positions: Vec<Vector3<f64>>,
    yaws: Vec<f64>,
    gripper: Vec<f64>,
}

impl Recorder {
    fn new(dt: f64, dim: usize, start: Vector3<f64>, yaw: f64, gripper: f64) -> Self {
        Self {
            dt,
            dim,
            times: vec![0.0],
            positions: vec![start],
            yaws: vec![yaw],
            gripper: vec![gripper],
        }
    }

    fn here(&self) -> Vector3<f64> {
        self.positions.last().copied().unwrap_or_else(Vector3::zeros)
    }

    fn yaw(&self) -> f64 {
        self.yaws.last().copied().unwrap_or(0.0)
    }

    fn push(&mut self, mut p: Vector3<f64>, yaw: f64, gripper: f64) {
        if self.dim == 2 {
            p.z = 0.0;
        }
        self.times.push(self.times.len() as f64 * self.dt);
        self.positions.push(p);
        self.yaws.push(yaw);
        self.gripper.push(gripper);
    }

    /// Travel along `curve` (parameter 0..1, starting where we are) in about `duration` seconds
    /// with a skewed minimum-jerk profile and smooth tremor of amplitude `tremor`; the yaw turns
    /// by the shortest way to `yaw_end`.
    fn stroke(
        &mut self,
        rng: &mut impl Rng,
        duration: f64,
        curve: &dyn Fn(f64) -> Vector3<f64>,
        tremor: f64,
        yaw_end: f64,
    ) {
        let n = (duration / self.dt).round().max(1.0) as usize;
        let skew = rng.random_range(-0.3..=0.3);
        let noise = Tremor::new(rng, tremor, self.dim);
        let yaw0 = self.yaw();
        let turn = wrap_angle(yaw_end - yaw0);
        let gripper = self.gripper.last().copied().unwrap_or(0.0);
        for i in 1..=n {
            let tau = i as f64 / n as f64;
            let s = minimum_jerk(tau + skew * tau * (1.0 - tau));
            self.push(curve(s) + noise.at(s), yaw0 + turn * s, gripper);
        }
    }

    /// Stay put for about `duration` seconds while the gripper moves smoothly to `gripper_end`.
    fn dwell(&mut self, duration: f64, gripper_end: f64) {
        let n = (duration / self.dt).round().max(1.0) as usize;
        let (p, yaw) = (self.here(), self.yaw());
        let g0 = self.gripper.last().copied().unwrap_or(0.0);
        for i in 1..=n {
            let s = minimum_jerk(i as f64 / n as f64);
            self.push(p, yaw, g0 + (gripper_end - g0) * s);
        }
    }

    /// A transit to `target` along a quadratic Bezier bowed by 10-25 % of the chord along
    /// `side` (a unit vector normal to the chord), 1.5-3 s, tremor ~1 % of the chord.
    fn transit(
        &mut self,
        rng: &mut impl Rng,
        target: Vector3<f64>,
        side: Vector3<f64>,
        yaw_end: f64,
    ) {
        let start = self.here();
        let length = (target - start).norm();
        let bow = rng.random_range(0.10..=0.25) * length;
        // The curve's peak deviation is half the control point's offset.
        let control = (start + target) / 2.0 + side * (2.0 * bow);
        let curve = move |s: f64| bezier(&start, &control, &target, s);
        let duration = rng.random_range(1.5..=3.0);
        let tremor = rng.random_range(0.008..=0.015) * length;
        self.stroke(rng, duration, &curve, tremor, yaw_end);
    }

    /// A straight, slower move (pick-and-place approach and retreat).
    fn straight(&mut self, rng: &mut impl Rng, target: Vector3<f64>) {
        let start = self.here();
        let length = (target - start).norm();
        let curve = move |s: f64| start + (target - start) * s;
        let duration = rng.random_range(0.8..=1.5);
        let tremor = rng.random_range(0.005..=0.01) * length;
        let yaw = self.yaw();
        self.stroke(rng, duration, &curve, tremor, yaw);
    }
}

/// Smooth tremor: per axis a sum of three sinusoids over the segment parameter, windowed by
/// sin(pi s) so it vanishes at both ends (the hand lands where it aims).
struct Tremor {
    terms: [[(f64, f64, f64); 3]; 3],
}

impl Tremor {
    fn new(rng: &mut impl Rng, amplitude: f64, dim: usize) -> Self {
        let mut terms = [[(0.0, 0.0, 0.0); 3]; 3];
        for axis_terms in terms.iter_mut().take(dim) {
            let mut weights = [0.0; 3];
            for (k, w) in weights.iter_mut().enumerate() {
                *w = rng.random_range(0.5..=1.0) / (k + 1) as f64;
            }
            let total: f64 = weights.iter().sum();
            for (k, term) in axis_terms.iter_mut().enumerate() {
                let freq = (k + 1) as f64 + rng.random::<f64>();
                let phase = rng.random_range(0.0..2.0 * PI);
                *term = (amplitude * weights[k] / total, freq, phase);
            }
        }
        Self { terms }
    }

    fn at(&self, s: f64) -> Vector3<f64> {
        let window = (PI * s).sin();
        let axis = |terms: &[(f64, f64, f64); 3]| {
            window * terms.iter().map(|(a, f, p)| a * (2.0 * PI * f * s + p).sin()).sum::<f64>()
        };
        Vector3::new(axis(&self.terms[0]), axis(&self.terms[1]), axis(&self.terms[2]))
    }
}

fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

fn bezier(p0: &Vector3<f64>, c: &Vector3<f64>, p1: &Vector3<f64>, s: f64) -> Vector3<f64> {
    let r = 1.0 - s;
    p0 * (r * r) + c * (2.0 * r * s) + p1 * (s * s)
}

fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w.is_finite() { w } else { 0.0 }
}

/// A planar unit normal to the chord, on a random side.
fn planar_side(rng: &mut impl Rng, from: &Vector3<f64>, to: &Vector3<f64>) -> Vector3<f64> {
    let d = to - from;
    let n = Vector3::new(-d.y, d.x, 0.0);
    let n = if n.norm() > 0.0 { n.normalize() } else { Vector3::x() };
    if rng.random_bool(0.5) { n } else { -n }
}

/// Aim point: the goal plus a small landing error, uniform in a disc of 0.2 x tolerance.
fn landing(rng: &mut impl Rng, goal: Vector3<f64>, tolerance: f64) -> Vector3<f64> {
    let r = 0.2 * tolerance * rng.random::<f64>().sqrt();
    let a = rng.random_range(0.0..2.0 * PI);
    goal + Vector3::new(r * a.cos(), r * a.sin(), 0.0)
}

fn dwell_time(rng: &mut impl Rng) -> f64 {
    rng.random_range(0.2..=0.5)
}

/// Start at the origin, visit each frame's origin in turn, dwelling at each.
fn visit_origins(rng: &mut impl Rng, dt: f64, start: Vector3<f64>, frames: &[Pose]) -> Recorder {
    let mut rec = Recorder::new(dt, 2, start, 0.0, 0.0);
    for f in frames {
        let target = landing(rng, f.translation, PLANAR_TOLERANCE);
        let side = planar_side(rng, &rec.here(), &target);
        rec.transit(rng, target, side, 0.0);
        rec.dwell(dwell_time(rng), 0.0);
    }
    rec
}

/// One stroke of the G, in frame-2 coordinates.
enum LetterStroke {
    Arc { from: f64, to: f64 },
    Line { from: Vector3<f64>, to: Vector3<f64> },
}

impl LetterStroke {
    fn at(&self, s: f64) -> Vector3<f64> {
        match self {
            LetterStroke::Arc { from, to } => {
                let a = from + (to - from) * s;
                Vector3::new(LETTER_RADIUS * a.cos(), LETTER_RADIUS * a.sin(), 0.0)
            }
            LetterStroke::Line { from, to } => from + (to - from) * s,
        }
    }

    fn length(&self) -> f64 {
        match self {
            LetterStroke::Arc { from, to } => LETTER_RADIUS * (to - from).abs(),
            LetterStroke::Line { from, to } => (to - from).norm(),
        }
    }
}

/// Bowl counter-clockwise from 45 deg round to 330 deg, up to the centre line, bar to the centre.
fn letter_strokes() -> [LetterStroke; 3] {
    let (from, to) = (45f64.to_radians(), 330f64.to_radians());
    let bowl_end = Vector3::new(LETTER_RADIUS * to.cos(), LETTER_RADIUS * to.sin(), 0.0);
    let bar_start = Vector3::new(bowl_end.x, 0.0, 0.0);
    [
        LetterStroke::Arc { from, to },
        LetterStroke::Line { from: bowl_end, to: bar_start },
        LetterStroke::Line { from: bar_start, to: Vector3::zeros() },
    ]
}

fn letter(rng: &mut impl Rng, dt: f64, start: Vector3<f64>, frames: &[Pose]) -> Recorder {
    let mut rec = Recorder::new(dt, 2, start, 0.0, 0.0);
    let (first, canvas) = (frames[0], frames[1]);
    let target = landing(rng, first.translation, PLANAR_TOLERANCE);
    let side = planar_side(rng, &rec.here(), &target);
    rec.transit(rng, target, side, 0.0);
    rec.dwell(dwell_time(rng), 0.0);
    let strokes = letter_strokes();
    let pen_down = canvas.point_to_world(&strokes[0].at(0.0));
    let side = planar_side(rng, &rec.here(), &pen_down);
    rec.transit(rng, pen_down, side, 0.0);
    // Tremor scales with the letter, not with each (short) stroke.
    let tremor = 0.01 * 2.0 * LETTER_RADIUS;
    let durations = [(2.0, 3.0), (0.4, 0.7), (0.5, 0.9)];
    let last = strokes.len() - 1;
    for (k, (stroke, (lo, hi))) in strokes.iter().zip(durations).enumerate() {
        let start = rec.here();
        let planned_start = canvas.point_to_world(&stroke.at(0.0));
        let planned_end = canvas.point_to_world(&stroke.at(1.0));
        let end = if k == last { landing(rng, planned_end, PLANAR_TOLERANCE) } else { planned_end };
        // Follow the planned stroke, blending out the difference between where the pen is and
        // where the stroke starts, and in the landing error at its end.
        let curve = |s: f64| {
            canvas.point_to_world(&stroke.at(s))
                + (start - planned_start) * (1.0 - s)
                + (end - planned_end) * s
        };
        let duration = rng.random_range(lo..=hi);
        rec.stroke(rng, duration, &curve, tremor, 0.0);
    }
    rec.dwell(dwell_time(rng), 0.0);
    rec
}

fn pick_place(rng: &mut impl Rng, dt: f64, start: Vector3<f64>, frames: &[Pose]) -> Recorder {
    let (object, place) = (frames[0], frames[1]);
    let above = Vector3::new(0.0, 0.0, APPROACH_HEIGHT);
    let mut rec = Recorder::new(dt, 3, start, 0.0, 0.0);
    let up_side = |rng: &mut dyn rand::RngCore, from: Vector3<f64>, to: Vector3<f64>| {
        // Bow mostly upwards (a hand lifts over the table), a little sideways.
        let d = (to - from).normalize();
        let up = Vector3::z() - d * d.z;
        let up = if up.norm() > 1e-9 { up.normalize() } else { Vector3::x() };
        let lateral = d.cross(&up);
        (up * rng.random_range(0.6..=1.0) + lateral * rng.random_range(-0.5..=0.5)).normalize()
    };
    let pre_grasp = object.point_to_world(&above);
    let side = up_side(rng, rec.here(), pre_grasp);
    rec.transit(rng, pre_grasp, side, object.yaw());
    let grasp = landing(rng, object.translation, PICK_PLACE_TOLERANCE);
    rec.straight(rng, grasp);
    rec.dwell(dwell_time(rng), 1.0);
    rec.straight(rng, pre_grasp);
    let pre_place = place.point_to_world(&above);
    let side = up_side(rng, rec.here(), pre_place);
    rec.transit(rng, pre_place, side, place.yaw());
    let release = landing(rng, place.translation, PICK_PLACE_TOLERANCE);
    rec.straight(rng, release);
    rec.dwell(dwell_time(rng), 0.0);
    rec.straight(rng, place.point_to_world(&(above * 1.5)));
    rec
}
