//! The motion model of the demonstrations: minimum-jerk Bezier segments with tremor and dwells,
//! sampled by a [`Recorder`] (with the gripper channel of pick-and-place).

use super::*;

/// Samples at a fixed rate plus the auxiliary channels (used by pick-and-place only).
pub(super) struct Recorder {
    pub(super) dt: f64,
    pub(super) dim: usize,
    pub(super) times: Vec<f64>,
    pub(super) positions: Vec<Vector3<f64>>,
    pub(super) yaws: Vec<f64>,
    pub(super) gripper: Vec<f64>,
}

impl Recorder {
    pub(super) fn new(dt: f64, dim: usize, start: Vector3<f64>, yaw: f64, gripper: f64) -> Self {
        Self {
            dt,
            dim,
            times: vec![0.0],
            positions: vec![start],
            yaws: vec![yaw],
            gripper: vec![gripper],
        }
    }

    pub(super) fn here(&self) -> Vector3<f64> {
        self.positions.last().copied().unwrap_or_else(Vector3::zeros)
    }

    pub(super) fn yaw(&self) -> f64 {
        self.yaws.last().copied().unwrap_or(0.0)
    }

    pub(super) fn push(&mut self, mut p: Vector3<f64>, yaw: f64, gripper: f64) {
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
    pub(super) fn stroke(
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
    pub(super) fn dwell(&mut self, duration: f64, gripper_end: f64) {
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
    pub(super) fn transit(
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
    pub(super) fn straight(&mut self, rng: &mut impl Rng, target: Vector3<f64>) {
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
pub(super) struct Tremor {
    terms: [[(f64, f64, f64); 3]; 3],
}

impl Tremor {
    pub(super) fn new(rng: &mut impl Rng, amplitude: f64, dim: usize) -> Self {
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

    pub(super) fn at(&self, s: f64) -> Vector3<f64> {
        let window = (PI * s).sin();
        let axis = |terms: &[(f64, f64, f64); 3]| {
            window * terms.iter().map(|(a, f, p)| a * (2.0 * PI * f * s + p).sin()).sum::<f64>()
        };
        Vector3::new(axis(&self.terms[0]), axis(&self.terms[1]), axis(&self.terms[2]))
    }
}

pub(super) fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

pub(super) fn bezier(
    p0: &Vector3<f64>,
    c: &Vector3<f64>,
    p1: &Vector3<f64>,
    s: f64,
) -> Vector3<f64> {
    let r = 1.0 - s;
    p0 * (r * r) + c * (2.0 * r * s) + p1 * (s * s)
}

pub(super) fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w.is_finite() { w } else { 0.0 }
}

/// A planar unit normal to the chord, on a random side.
pub(super) fn planar_side(
    rng: &mut impl Rng,
    from: &Vector3<f64>,
    to: &Vector3<f64>,
) -> Vector3<f64> {
    let d = to - from;
    let n = Vector3::new(-d.y, d.x, 0.0);
    let n = if n.norm() > 0.0 { n.normalize() } else { Vector3::x() };
    if rng.random_bool(0.5) { n } else { -n }
}

/// Aim point: the goal plus a small landing error, uniform in a disc of 0.2 x tolerance.
pub(super) fn landing(rng: &mut impl Rng, goal: Vector3<f64>, tolerance: f64) -> Vector3<f64> {
    let r = 0.2 * tolerance * rng.random::<f64>().sqrt();
    let a = rng.random_range(0.0..2.0 * PI);
    goal + Vector3::new(r * a.cos(), r * a.sin(), 0.0)
}

pub(super) fn dwell_time(rng: &mut impl Rng) -> f64 {
    rng.random_range(0.2..=0.5)
}

/// Start at the origin, visit each frame's origin in turn, dwelling at each.
pub(super) fn visit_origins(
    rng: &mut impl Rng,
    dt: f64,
    start: Vector3<f64>,
    frames: &[Pose],
) -> Recorder {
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
pub(super) enum LetterStroke {
    Arc { from: f64, to: f64 },
    Line { from: Vector3<f64>, to: Vector3<f64> },
}

impl LetterStroke {
    pub(super) fn at(&self, s: f64) -> Vector3<f64> {
        match self {
            LetterStroke::Arc { from, to } => {
                let a = from + (to - from) * s;
                Vector3::new(LETTER_RADIUS * a.cos(), LETTER_RADIUS * a.sin(), 0.0)
            }
            LetterStroke::Line { from, to } => from + (to - from) * s,
        }
    }

    pub(super) fn length(&self) -> f64 {
        match self {
            LetterStroke::Arc { from, to } => LETTER_RADIUS * (to - from).abs(),
            LetterStroke::Line { from, to } => (to - from).norm(),
        }
    }
}

/// Bowl counter-clockwise from 45 deg round to 330 deg, up to the centre line, bar to the centre.
pub(super) fn letter_strokes() -> [LetterStroke; 3] {
    let (from, to) = (45f64.to_radians(), 330f64.to_radians());
    let bowl_end = Vector3::new(LETTER_RADIUS * to.cos(), LETTER_RADIUS * to.sin(), 0.0);
    let bar_start = Vector3::new(bowl_end.x, 0.0, 0.0);
    [
        LetterStroke::Arc { from, to },
        LetterStroke::Line { from: bowl_end, to: bar_start },
        LetterStroke::Line { from: bar_start, to: Vector3::zeros() },
    ]
}

pub(super) fn letter(
    rng: &mut impl Rng,
    dt: f64,
    start: Vector3<f64>,
    frames: &[Pose],
) -> Recorder {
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

pub(super) fn pick_place(
    rng: &mut impl Rng,
    dt: f64,
    start: Vector3<f64>,
    frames: &[Pose],
) -> Recorder {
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
