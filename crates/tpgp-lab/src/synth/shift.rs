//! Out-of-distribution configurations: one property of the frame configuration moved outside
//! the training range ([`Shift`]).

use super::*;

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

    pub(super) fn index(self) -> u64 {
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
pub(super) fn shifted_configuration(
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
pub(super) fn shifted_origins(rng: &mut impl Rng, count: usize, shift: Shift) -> Vec<Vector3<f64>> {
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
pub(super) fn ring_point(rng: &mut impl Rng, lo: f64, hi: f64) -> Vector3<f64> {
    let a = rng.random_range(-PI..PI);
    let r = rng.random_range(lo..=hi);
    Vector3::new(r * a.cos(), r * a.sin(), 0.0)
}

/// A direction drawn uniformly on the unit sphere (rejection sampling in the cube).
pub(crate) fn random_unit<R: Rng + ?Sized>(rng: &mut R) -> Vector3<f64> {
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
pub(super) fn off_table(rng: &mut impl Rng) -> Vector3<f64> {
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
