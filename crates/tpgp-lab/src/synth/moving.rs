//! The moving-frame set: configurations whose last goal frame slides and turns during the
//! skill ([`FrameMotion`], [`generate_moving`]).

use super::*;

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
pub(super) fn moving_configuration(task: Task, rng: &mut impl Rng) -> (Vec<Pose>, FrameMotion) {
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
pub(super) fn keeps_training_rules(task: Task, frames: &[Pose], motion: &FrameMotion) -> bool {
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
