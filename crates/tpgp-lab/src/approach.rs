//! A second synthetic generator, written independently of [`crate::synth`] and with another
//! motion model: goals approached along a direction and dwelt on.
//!
//! What differs from `synth` (whose strokes are minimum-jerk Bezier curves with a short dwell):
//! - **Dynamics, not curves.** The hand is a critically damped second-order system,
//!   `x'' = w^2 (s - x) - 2 w x'`, tracking a setpoint `s` that moves along a polyline of
//!   waypoints at a piecewise-constant speed, with an Ornstein-Uhlenbeck drift added to the
//!   setpoint while it travels (so the hand lags, cuts corners and wanders, and no two transits
//!   have the same shape). Integrated at 1 ms.
//! - **Approach and dwell.** Each goal has an approach axis fixed in its frame; the hand goes to
//!   a standoff point on that axis and moves in along it slowly. [`Scene::Reach`] then rests
//!   2-5 s (a person checking, or a slow GUI) and leaves straight for the next goal;
//!   [`Scene::GraspPlace`] rests 1-2.5 s while the gripper closes or opens and leaves back
//!   along the axis. Dwells are a large share of each demonstration (over half for `Reach`).
//! - **Frames with arbitrary rotations.** Planar frames take every yaw; spatial frames every
//!   yaw and a tilt of up to 45 degrees about a random horizontal axis, so the approach axis
//!   (the frame's local z) points anywhere in a cone around the vertical.
//! - **Millimetres**, measurement noise (0.2-0.3 mm) on every recorded position, a recording
//!   rate drawn per demonstration in 30-120 Hz and stamps jittered by up to 20 % of the period.
//! - [`Scene::Reach`] has a distractor frame that no demonstration comes near.
//!
//! Streams as in `synth` (training demonstration `i` uses ChaCha stream `2 i` of the seed, test
//! configuration `j` stream `2 j + 1`, shifted sets far away), so a seed fixes the set.
//!
//! ```
//! use tpgp_lab::approach::{Scene, generate};
//! let set = generate(Scene::Reach, 4, 2, 3).unwrap();
//! let goals = set.world_goals(set.train[0].frames());
//! assert!(tpgp_core::metrics::ordered_success(set.train[0].positions(), &goals, set.tolerance));
//! ```

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use nalgebra::{Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use tpgp_core::demo::{DemoError, Demonstration};
use tpgp_core::geometry::Pose;

use crate::synth::{Goal, TaskSet, random_unit, segment_distance};

/// Integration step of the hand's dynamics, seconds.
const SIM_STEP: f64 = 1e-3;
/// [`Scene::Reach`]: frame origins are drawn in `[-REACH_BOUND, REACH_BOUND]^2` (mm).
pub const REACH_BOUND: f64 = 300.0;
/// [`Scene::Reach`]: least distance between two frame origins and from the start (mm).
pub const REACH_SPACING: f64 = 150.0;
/// [`Scene::Reach`]: success tolerance (mm).
pub const REACH_TOLERANCE: f64 = 15.0;
/// [`Scene::Reach`]: no demonstration comes closer than this to the distractor (mm).
pub const DISTRACTOR_CLEARANCE: f64 = 100.0;
/// [`Scene::GraspPlace`]: success tolerance (mm), the issue's 2 cm.
pub const GRASP_TOLERANCE: f64 = 20.0;
/// [`Scene::GraspPlace`]: home point the demonstrations start near (mm).
pub const HOME: [f64; 3] = [350.0, 0.0, 450.0];
/// [`Scene::GraspPlace`]: centre and side of the table square frames are drawn in (mm).
pub const TABLE: ([f64; 2], f64) = ([600.0, 0.0], 800.0);
/// [`Scene::GraspPlace`]: least horizontal distance between object and place (mm).
pub const TABLE_SPACING: f64 = 250.0;
/// [`Scene::GraspPlace`]: largest tilt of a training frame's approach axis from the vertical.
pub const MAX_TILT_DEG: f64 = 45.0;

/// The scenes this generator draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scene {
    /// Planar: reach frame `first`'s origin along its x axis, dwell, leave, then reach
    /// `second`'s the same way and rest there; frame `distractor` is never visited.
    Reach,
    /// Spatial: grasp at the object frame's origin approached along its z axis (gripper closes
    /// during the dwell), lift back out, place at the place frame's origin the same way
    /// (gripper opens), retreat.
    GraspPlace,
}

impl Scene {
    /// Every scene.
    pub const ALL: [Scene; 2] = [Scene::Reach, Scene::GraspPlace];

    /// Name used in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Scene::Reach => "approach_reach",
            Scene::GraspPlace => "approach_grasp_place",
        }
    }

    /// Spatial dimension.
    pub fn dim(self) -> usize {
        match self {
            Scene::Reach => 2,
            Scene::GraspPlace => 3,
        }
    }

    /// Frame names, in pose order.
    pub fn frame_names(self) -> &'static [&'static str] {
        match self {
            Scene::Reach => &["first", "second", "distractor"],
            Scene::GraspPlace => &["object", "place"],
        }
    }

    /// Goals in the order they must be reached: each visited frame's origin.
    pub fn goals(self) -> Vec<Goal> {
        (0..2).map(|frame| Goal { frame, local: Vector3::zeros() }).collect()
    }

    /// Distance within which a goal counts as reached (mm).
    pub fn tolerance(self) -> f64 {
        match self {
            Scene::Reach => REACH_TOLERANCE,
            Scene::GraspPlace => GRASP_TOLERANCE,
        }
    }

    /// Frames no demonstration visits (their relevance should stay near 0).
    pub fn unvisited_frames(self) -> &'static [usize] {
        match self {
            Scene::Reach => &[2],
            Scene::GraspPlace => &[],
        }
    }

    fn nominal_start(self) -> Vector3<f64> {
        match self {
            Scene::Reach => Vector3::zeros(),
            Scene::GraspPlace => Vector3::from(HOME),
        }
    }
}

impl fmt::Display for Scene {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scene {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scene::ALL.into_iter().find(|t| t.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Scene::ALL.iter().map(|t| t.name()).collect();
            format!("unknown scene '{s}'; expected one of {}", names.join(", "))
        })
    }
}

/// Out-of-distribution configurations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SceneShift {
    /// Frames farther out: planar origins 400-550 mm from the start (training ones at most
    /// 424); spatial ones 100-300 mm outside the table square.
    Far,
    /// The start 60-120 mm away from its training range (planar training starts lie within
    /// 20 mm of the origin, spatial ones within 20 mm of [`HOME`]).
    Start,
    /// Spatial only: approach axes tilted 55-75 degrees from the vertical (training: up to
    /// [`MAX_TILT_DEG`]).
    Tilted,
}

impl SceneShift {
    /// Every shift.
    pub const ALL: [SceneShift; 3] = [SceneShift::Far, SceneShift::Start, SceneShift::Tilted];

    /// Name used in tables.
    pub fn name(self) -> &'static str {
        match self {
            SceneShift::Far => "far",
            SceneShift::Start => "start",
            SceneShift::Tilted => "tilted",
        }
    }

    /// Whether `scene` has this shift.
    pub fn applies_to(self, scene: Scene) -> bool {
        self != SceneShift::Tilted || scene == Scene::GraspPlace
    }
}

/// Errors of the generator.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ApproachError {
    /// The shift does not exist for the scene.
    #[error("scene {scene}: shift '{shift}' does not apply (planar frames already take every yaw)")]
    ShiftNotApplicable {
        /// The scene.
        scene: Scene,
        /// The shift's name.
        shift: &'static str,
    },
    /// The generated samples failed demonstration validation (a bug, reported not hidden).
    #[error("generated demonstration is invalid: {0}")]
    Demo(#[from] DemoError),
}

/// A generated set of a scene: training demonstrations and held-out configurations with their
/// own demonstrations (the Frechet reference); tolerance in mm.
pub type SceneSet = TaskSet<Scene>;

/// `n_train` training demonstrations and `n_test` held-out configurations of `scene`.
pub fn generate(
    scene: Scene,
    n_train: usize,
    n_test: usize,
    seed: u64,
) -> Result<SceneSet, ApproachError> {
    let one = |stream: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let (start, frames) = configuration(scene, None, &mut rng);
        demonstrate(scene, start, &frames, &mut rng)
    };
    let train = (0..n_train as u64).map(|i| one(2 * i)).collect::<Result<Vec<_>, _>>()?;
    let test = (0..n_test as u64).map(|j| one(2 * j + 1)).collect::<Result<Vec<_>, _>>()?;
    Ok(TaskSet {
        task: scene,
        dim: scene.dim(),
        frame_names: scene.frame_names().iter().map(|s| s.to_string()).collect(),
        goals: scene.goals(),
        tolerance: scene.tolerance(),
        train,
        test,
    })
}

/// `n` out-of-distribution configurations of `scene` under `shift`, each with its own
/// demonstration; configuration `j` uses ChaCha stream `2^32 (shift + 1) + j` of the seed.
pub fn generate_shifted(
    scene: Scene,
    shift: SceneShift,
    n: usize,
    seed: u64,
) -> Result<Vec<Demonstration>, ApproachError> {
    if !shift.applies_to(scene) {
        return Err(ApproachError::ShiftNotApplicable { scene, shift: shift.name() });
    }
    let index = SceneShift::ALL.iter().position(|s| *s == shift).unwrap_or(0) as u64;
    (0..n as u64)
        .map(|j| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((index + 1) << 32 | j);
            let (start, frames) = configuration(scene, Some(shift), &mut rng);
            demonstrate(scene, start, &frames, &mut rng)
        })
        .collect()
}

/// A start and frame poses drawn as [`generate`] draws its training and held-out ones (for
/// benchmarks that choose among such configurations, `tpgp bench active`).
pub fn random_configuration(scene: Scene, rng: &mut impl Rng) -> (Vector3<f64>, Vec<Pose>) {
    configuration(scene, None, rng)
}

/// A start and frame poses, in distribution or under `shift`.
fn configuration(
    scene: Scene,
    shift: Option<SceneShift>,
    rng: &mut impl Rng,
) -> (Vector3<f64>, Vec<Pose>) {
    let jitter = |rng: &mut dyn rand::RngCore, lo: f64, hi: f64| -> Vector3<f64> {
        let dir = if scene.dim() == 2 {
            let a = rng.random_range(-PI..PI);
            Vector3::new(a.cos(), a.sin(), 0.0)
        } else {
            random_unit(rng)
        };
        dir * rng.random_range(lo..=hi)
    };
    let start = scene.nominal_start()
        + if shift == Some(SceneShift::Start) {
            jitter(rng, 60.0, 120.0)
        } else {
            jitter(rng, 0.0, 20.0)
        };
    let frames = match scene {
        Scene::Reach => reach_frames(rng, start, shift == Some(SceneShift::Far)),
        Scene::GraspPlace => table_frames(rng, shift),
    };
    (start, frames)
}

fn planar(origin: Vector3<f64>, yaw: f64) -> Pose {
    Pose {
        translation: Vector3::new(origin.x, origin.y, 0.0),
        rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    }
}

/// [`Scene::Reach`]: the approach point's distance from its goal, on the approach axis (mm).
pub const REACH_STANDOFF: f64 = 80.0;
/// [`Scene::GraspPlace`]: the approach point's distance from its goal, and how far the lift
/// goes back out (mm).
pub const GRASP_STANDOFF: f64 = 100.0;

/// Standoff distance of the approach point from a goal (mm).
fn standoff(scene: Scene) -> f64 {
    match scene {
        Scene::Reach => REACH_STANDOFF,
        Scene::GraspPlace => GRASP_STANDOFF,
    }
}

/// The approach point of a frame: on its approach axis (local x planar, local z spatial).
fn approach_point(scene: Scene, frame: &Pose) -> Vector3<f64> {
    let axis = if scene.dim() == 2 { Vector3::x() } else { Vector3::z() };
    frame.point_to_world(&(axis * standoff(scene)))
}

fn reach_frames(rng: &mut impl Rng, start: Vector3<f64>, far: bool) -> Vec<Pose> {
    loop {
        let origin = |rng: &mut dyn rand::RngCore| {
            if far {
                let a = rng.random_range(-PI..PI);
                let r = rng.random_range(400.0..=550.0);
                Vector3::new(r * a.cos(), r * a.sin(), 0.0)
            } else {
                Vector3::new(
                    rng.random_range(-REACH_BOUND..=REACH_BOUND),
                    rng.random_range(-REACH_BOUND..=REACH_BOUND),
                    0.0,
                )
            }
        };
        let a = origin(rng);
        let b = origin(rng);
        let (ya, yb) = (rng.random_range(-PI..PI), rng.random_range(-PI..PI));
        let (fa, fb) = (planar(a, ya), planar(b, yb));
        let spaced = (a - start).norm() >= REACH_SPACING
            && (b - start).norm() >= REACH_SPACING
            && (a - b).norm() >= REACH_SPACING;
        // The approach points must not sit on the other goal.
        let (pa, pb) = (approach_point(Scene::Reach, &fa), approach_point(Scene::Reach, &fb));
        if !spaced || (pa - b).norm() < 60.0 || (pb - a).norm() < 60.0 {
            continue;
        }
        // The distractor stays off the route with room for the hand's wandering.
        let route = [start, pa, a, pa, pb, b];
        let bound = if far { 550.0 } else { REACH_BOUND + 100.0 };
        let found = (0..500).map(|_| {
            Vector3::new(rng.random_range(-bound..=bound), rng.random_range(-bound..=bound), 0.0)
        });
        let mut distractor = None;
        for c in found {
            if route
                .windows(2)
                .all(|w| segment_distance(&c, &w[0], &w[1]) >= 2.0 * DISTRACTOR_CLEARANCE)
            {
                distractor = Some(c);
                break;
            }
        }
        if let Some(c) = distractor {
            return vec![fa, fb, planar(c, rng.random_range(-PI..PI))];
        }
    }
}

fn table_frames(rng: &mut impl Rng, shift: Option<SceneShift>) -> Vec<Pose> {
    let ([cx, cy], side) = TABLE;
    let half = side / 2.0;
    let origin = |rng: &mut dyn rand::RngCore| {
        let z = rng.random_range(0.0..=100.0);
        if shift == Some(SceneShift::Far) {
            // Outside the square by 100-300 mm on a random side.
            let out = half + rng.random_range(100.0..=300.0);
            let along = rng.random_range(-half..=half);
            match rng.random_range(0..3) {
                0 => Vector3::new(cx + out, cy + along, z),
                1 => Vector3::new(cx + along, cy + out, z),
                _ => Vector3::new(cx + along, cy - out, z),
            }
        } else {
            Vector3::new(
                cx + rng.random_range(-half..=half),
                cy + rng.random_range(-half..=half),
                z,
            )
        }
    };
    let (object, place) = loop {
        let (a, b) = (origin(rng), origin(rng));
        if (a - b).xy().norm() >= TABLE_SPACING {
            break (a, b);
        }
    };
    let (lo, hi) =
        if shift == Some(SceneShift::Tilted) { (55.0, 75.0) } else { (0.0, MAX_TILT_DEG) };
    [object, place]
        .into_iter()
        .map(|o| {
            let yaw =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-PI..PI));
            let a = rng.random_range(-PI..PI);
            let axis = Unit::new_normalize(Vector3::new(a.cos(), a.sin(), 0.0));
            let tilt = rng.random_range(lo..=hi).to_radians();
            Pose { translation: o, rotation: UnitQuaternion::from_axis_angle(&axis, tilt) * yaw }
        })
        .collect()
}

/// One leg of the setpoint's path.
struct Leg {
    to: Vector3<f64>,
    /// Setpoint speed (mm/s).
    speed: f64,
    /// Ornstein-Uhlenbeck drift amplitude while on this leg (mm, stationary std).
    drift: f64,
    /// Seconds the setpoint rests at `to` once there.
    rest: f64,
    /// Gripper value reached during the rest (smoothly, in its middle third).
    gripper: f64,
    /// Hand orientation at the end of the leg (reached in proportion to the leg's progress).
    orientation: UnitQuaternion<f64>,
}

/// The hand's record: samples at the recording rate with stamp jitter and measurement noise.
struct Hand {
    x: Vector3<f64>,
    v: Vector3<f64>,
    omega: f64,
    drift: Vector3<f64>,
    /// Correlation time of the drift (s).
    tau: f64,
    gripper: f64,
    orientation: UnitQuaternion<f64>,
    t: f64,
    period: f64,
    next_stamp: f64,
    noise: f64,
    dim: usize,
    times: Vec<f64>,
    positions: Vec<Vector3<f64>>,
    grippers: Vec<f64>,
    orientations: Vec<UnitQuaternion<f64>>,
}

impl Hand {
    /// Advance the dynamics one step towards `setpoint` and record when a stamp is due.
    fn step(&mut self, rng: &mut impl Rng, setpoint: Vector3<f64>, drift: f64) {
        // Exact OU update over one step; the drift fades where the leg has none.
        let a = (-SIM_STEP / self.tau).exp();
        let kick = drift * (1.0 - a * a).sqrt();
        let mut n = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * kick;
        if self.dim == 2 {
            n.z = 0.0;
        }
        self.drift = self.drift * a + n;
        let target = setpoint + self.drift;
        let w = self.omega;
        let acc = (target - self.x) * (w * w) - self.v * (2.0 * w);
        // Semi-implicit Euler: stable for w h << 1 (w <= 20 rad/s, h = 1 ms).
        self.v += acc * SIM_STEP;
        self.x += self.v * SIM_STEP;
        self.t += SIM_STEP;
        if self.t >= self.next_stamp {
            let mut p = self.x + Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * self.noise;
            if self.dim == 2 {
                p.z = 0.0;
            }
            self.times.push(self.t);
            self.positions.push(p);
            self.grippers.push(self.gripper);
            self.orientations.push(self.orientation);
            self.next_stamp += self.period * (1.0 + rng.random_range(-0.2..=0.2));
        }
    }

    /// Run the setpoint along `leg` and rest at its end.
    fn follow(&mut self, rng: &mut impl Rng, from: Vector3<f64>, leg: &Leg) {
        let length = (leg.to - from).norm();
        let duration = length / leg.speed;
        let steps = (duration / SIM_STEP).ceil() as usize;
        let q0 = self.orientation;
        for k in 1..=steps {
            let s = (k as f64 / steps as f64).min(1.0);
            self.orientation = q0.slerp(&leg.orientation, s);
            self.step(rng, from + (leg.to - from) * s, leg.drift);
        }
        let rest = (leg.rest / SIM_STEP).ceil() as usize;
        let g0 = self.gripper;
        for k in 1..=rest {
            let s = ((k as f64 / rest as f64 - 1.0 / 3.0) * 3.0).clamp(0.0, 1.0);
            self.gripper = g0 + (leg.gripper - g0) * (3.0 * s * s - 2.0 * s * s * s);
            self.step(rng, leg.to, 0.0);
        }
    }
}

/// A standard normal draw (Box-Muller).
fn gauss(rng: &mut impl Rng) -> f64 {
    let u: f64 = rng.random_range(f64::EPSILON..1.0);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
}

/// A via point for a transit from `a` to `b`: off the chord by up to 25 % of its length
/// (either side in the plane; mostly upwards in space, as a hand lifts over a table).
fn via(rng: &mut impl Rng, dim: usize, a: Vector3<f64>, b: Vector3<f64>) -> Vector3<f64> {
    let d = b - a;
    let len = d.norm();
    let mid = a + d * rng.random_range(0.35..=0.65);
    if dim == 2 {
        let n = Vector3::new(-d.y, d.x, 0.0) / len.max(1e-9);
        mid + n * (rng.random_range(-0.25..=0.25) * len)
    } else {
        let up = Vector3::z() - d * (d.z / (len * len).max(1e-9));
        let up = if up.norm() > 1e-9 { up.normalize() } else { Vector3::x() };
        let lateral = d.cross(&up).normalize();
        mid + up * (rng.random_range(0.1..=0.3) * len)
            + lateral * (rng.random_range(-0.1..=0.1) * len)
    }
}

/// The hand's orientation when working in `frame`: its z axis into the frame along the
/// approach axis (spatial); planar demonstrations carry no orientation.
fn tool_orientation(frame: &Pose) -> UnitQuaternion<f64> {
    frame.rotation * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

/// One demonstration of `scene` from `start` for `frames`.
pub fn demonstrate(
    scene: Scene,
    start: Vector3<f64>,
    frames: &[Pose],
    rng: &mut impl Rng,
) -> Result<Demonstration, ApproachError> {
    let dim = scene.dim();
    let rate = rng.random_range(30.0..=120.0);
    let home = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
    let mut hand = Hand {
        x: start,
        v: Vector3::zeros(),
        omega: rng.random_range(12.0..=20.0),
        drift: Vector3::zeros(),
        tau: rng.random_range(0.15..=0.3),
        gripper: 0.0,
        orientation: home,
        t: 0.0,
        period: 1.0 / rate,
        next_stamp: 1.0 / rate,
        noise: rng.random_range(0.2..=0.3),
        dim,
        times: vec![0.0],
        positions: vec![start],
        grippers: vec![0.0],
        orientations: vec![home],
    };
    let (transit_speed, approach_speed, drift) = match scene {
        Scene::Reach => (rng.random_range(250.0..=400.0), rng.random_range(60.0..=100.0), 8.0),
        Scene::GraspPlace => {
            (rng.random_range(300.0..=450.0), rng.random_range(60.0..=100.0), 10.0)
        }
    };
    // A short pause before moving, as a person settles.
    let pause = Leg {
        to: start,
        speed: 1.0,
        drift: 0.0,
        rest: rng.random_range(0.1..=0.4),
        gripper: 0.0,
        orientation: home,
    };
    hand.follow(rng, start, &pause);
    let visited = &frames[..2];
    let mut here = start;
    for (k, frame) in visited.iter().enumerate() {
        let pre = approach_point(scene, frame);
        let tool = if dim == 3 { tool_orientation(frame) } else { home };
        let aim = frame.translation;
        let gripper = if scene == Scene::GraspPlace { if k == 0 { 1.0 } else { 0.0 } } else { 0.0 };
        let mid = via(rng, dim, here, pre);
        let dwell = match scene {
            Scene::Reach => rng.random_range(2.0..=5.0),
            Scene::GraspPlace => rng.random_range(1.0..=2.5),
        };
        let legs = [
            Leg {
                to: mid,
                speed: transit_speed,
                drift,
                rest: 0.0,
                gripper: hand.gripper,
                orientation: hand.orientation.slerp(&tool, 0.5),
            },
            Leg {
                to: pre,
                speed: transit_speed,
                drift,
                rest: rng.random_range(0.0..=0.2),
                gripper: hand.gripper,
                orientation: tool,
            },
            Leg {
                to: aim,
                speed: approach_speed,
                drift: 0.0,
                rest: dwell,
                gripper,
                orientation: tool,
            },
        ];
        for leg in &legs {
            hand.follow(rng, here, leg);
            here = leg.to;
        }
        if scene == Scene::GraspPlace {
            let back = Leg {
                to: pre,
                speed: approach_speed * rng.random_range(1.0..=1.5),
                drift: 0.0,
                rest: 0.0,
                gripper,
                orientation: tool,
            };
            hand.follow(rng, here, &back);
            here = pre;
        }
    }
    // Let the hand settle where the setpoint ended.
    let settle = Leg {
        to: here,
        speed: 1.0,
        drift: 0.0,
        rest: rng.random_range(0.3..=0.6),
        gripper: hand.gripper,
        orientation: hand.orientation,
    };
    hand.follow(rng, here, &settle);
    let Hand { times, positions, grippers, orientations, .. } = hand;
    let demo = Demonstration::new(dim, times, positions, frames.to_vec())?;
    Ok(match scene {
        Scene::Reach => demo,
        Scene::GraspPlace => demo.with_orientations(orientations)?.with_gripper(grippers)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tpgp_core::metrics::ordered_success;

    #[test]
    fn demonstrations_reach_their_goals_dwell_and_avoid_the_distractor() {
        for scene in Scene::ALL {
            let set = generate(scene, 6, 4, 11).unwrap();
            for d in set.train.iter().chain(&set.test) {
                let goals = set.world_goals(d.frames());
                assert!(ordered_success(d.positions(), &goals, 0.5 * set.tolerance), "{scene}");
                // At least 0.5 s within the tolerance of each goal (the dwell).
                for g in &goals {
                    let near: Vec<f64> = d
                        .times()
                        .iter()
                        .zip(d.positions())
                        .filter(|(_, p)| (*p - g).norm() < set.tolerance)
                        .map(|(t, _)| *t)
                        .collect();
                    assert!(near.last().unwrap() - near[0] > 0.5, "{scene}: no dwell at {g:?}");
                }
                for &f in scene.unvisited_frames() {
                    let c = d.frames()[f].translation;
                    let closest =
                        d.positions().iter().map(|p| (p - c).norm()).fold(f64::MAX, f64::min);
                    assert!(closest > DISTRACTOR_CLEARANCE, "{scene}: distractor at {closest}");
                }
            }
        }
    }

    #[test]
    fn goals_are_approached_along_the_frame_axis() {
        let set = generate(Scene::GraspPlace, 5, 0, 4).unwrap();
        for d in &set.train {
            let object = d.frames()[0];
            // Every sample within 60 mm of the object lies within 25 degrees of its z axis
            // (the last part of the approach and the lift are straight along it).
            let axis = object.rotation * Vector3::z();
            for p in d.positions() {
                let r = p - object.translation;
                if r.norm() < 60.0 && r.norm() > 25.0 {
                    assert!(r.normalize().dot(&axis) > 25f64.to_radians().cos(), "{r:?}");
                }
            }
        }
    }

    #[test]
    fn same_seed_same_set_and_shifts_lie_outside() {
        assert_eq!(
            generate(Scene::Reach, 3, 2, 9).unwrap(),
            generate(Scene::Reach, 3, 2, 9).unwrap()
        );
        assert_ne!(
            generate(Scene::Reach, 3, 0, 9).unwrap().train,
            generate(Scene::Reach, 3, 0, 10).unwrap().train
        );
        for d in generate_shifted(Scene::Reach, SceneShift::Far, 5, 2).unwrap() {
            assert!(d.frames()[..2].iter().all(|f| f.translation.norm() >= 400.0));
        }
        for d in generate_shifted(Scene::GraspPlace, SceneShift::Tilted, 5, 2).unwrap() {
            for f in &d.frames()[..2] {
                let tilt = (f.rotation * Vector3::z()).z.acos().to_degrees();
                assert!((55.0 - 1e-9..=75.0 + 1e-9).contains(&tilt), "{tilt}");
            }
        }
        assert!(generate_shifted(Scene::Reach, SceneShift::Tilted, 1, 2).is_err());
    }
}
