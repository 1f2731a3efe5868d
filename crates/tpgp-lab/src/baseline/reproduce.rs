//! Reproducing with a fitted TP-GMM: the product of the frames' Gaussians (GMR reference)
//! and its LQR tracking, once or receding-horizon for moving frames.

use super::*;

impl TpGmm {
    fn check_inputs(&self, start: &Vector3<f64>, frames: &[Pose]) -> Result<(), BaselineError> {
        if frames.len() != self.frames {
            return Err(BaselineError::FrameCount { expected: self.frames, got: frames.len() });
        }
        for (i, v) in start.iter().enumerate() {
            check_finite(|| format!("start[{i}]"), *v)?;
        }
        if self.dim == 2 && start.z != 0.0 {
            return Err(BaselineError::NotPlanar(format!("the start has z = {}", start.z)));
        }
        for (j, f) in frames.iter().enumerate() {
            for v in f.translation.iter().chain(f.rotation.coords.iter()) {
                check_finite(|| format!("frame pose {j}"), *v)?;
            }
            if self.dim == 2 && !f.is_planar(1e-9) {
                return Err(BaselineError::NotPlanar(format!(
                    "frame {j} is not a planar (yaw-only, z = 0) pose"
                )));
            }
        }
        Ok(())
    }

    /// The world GMM over `[t, x, v]` for a frame configuration: per component, the product of
    /// its frame Gaussians moved to the world. Returns `(priors, components)`.
    pub fn world_gmm(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
    ) -> Result<(Vec<f64>, Vec<Gaussian>), BaselineError> {
        self.check_inputs(start, frames)?;
        let dim = self.dim;
        let d = 1 + 2 * dim;
        let mut poses = frames.to_vec();
        if self.start_frame {
            poses.push(start_pose(start));
        }
        let maps: Vec<(DMatrix<f64>, DVector<f64>)> = poses
            .iter()
            .map(|p| {
                let r = rotation_block(p, dim);
                let mut a = DMatrix::zeros(d, d);
                a[(0, 0)] = 1.0;
                a.view_mut((1, 1), (dim, dim)).copy_from(&r);
                a.view_mut((1 + dim, 1 + dim), (dim, dim)).copy_from(&r);
                let mut b = DVector::zeros(d);
                for c in 0..dim {
                    b[1 + c] = p.translation[c];
                }
                (a, b)
            })
            .collect();
        let mut world = Vec::with_capacity(self.components());
        for k in 0..self.components() {
            let factors: Vec<Gaussian> = maps
                .iter()
                .enumerate()
                .map(|(j, (a, b))| {
                    self.frame_gaussian(k, j)
                        .map(|g| g.transform(a, b))
                        .ok_or_else(|| BaselineError::InvalidModel(format!("no component {k}/{j}")))
                })
                .collect::<Result<_, _>>()?;
            world.push(gaussian::product(&factors)?);
        }
        Ok((self.priors.clone(), world))
    }

    /// GMR of `[x, v]` on progress over `steps` uniform points in `[0, 1]`.
    pub fn reference(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        steps: usize,
    ) -> Result<Reference, BaselineError> {
        if steps < 2 {
            return Err(BaselineError::Config {
                field: "steps",
                value: steps.to_string(),
                expected: "at least 2",
            });
        }
        let (priors, world) = self.world_gmm(start, frames)?;
        let mut out = Reference {
            progress: Vec::with_capacity(steps),
            mean: Vec::with_capacity(steps),
            cov: Vec::with_capacity(steps),
        };
        for i in 0..steps {
            let t = i as f64 / (steps - 1) as f64;
            let (g, _) = gaussian::gmr(&priors, &world, &DVector::from_element(1, t))?;
            out.progress.push(t);
            out.mean.push(g.mean);
            out.cov.push(g.cov);
        }
        Ok(out)
    }

    /// Reproduce the skill from `start` (zero velocity) for the task frames `frames`, with the
    /// model's default number of steps.
    pub fn reproduce(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        method: Reproduction,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        self.reproduce_steps(start, frames, method, self.steps)
    }

    /// [`TpGmm::reproduce`] over `steps` points.
    pub fn reproduce_steps(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        method: Reproduction,
        steps: usize,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        let reference = self.reference(start, frames, steps)?;
        match method {
            Reproduction::Gmr => Ok(reference.positions()),
            Reproduction::Lqr => self.track(start, &reference),
        }
    }

    /// Track a reference with the LQR of the module notes, from `start` at rest.
    pub fn track(
        &self,
        start: &Vector3<f64>,
        reference: &Reference,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        let dim = self.dim;
        let steps = reference.mean.len();
        if steps < 2 || reference.cov.len() != steps {
            return Err(BaselineError::Internal(format!(
                "reference of {steps} means and {} covariances",
                reference.cov.len()
            )));
        }
        let dt = 1.0 / (steps - 1) as f64;
        let (a, b) = lqr::double_integrator(dim, dt);
        let q = self.state_weights(reference)?;
        let r = self.control_weight();
        let sol = lqr::track(&a, &b, &q, &reference.mean, &r, &self.rest_state(start))?;
        Ok(sol.states.iter().map(|s| to_point(s, dim)).collect())
    }

    /// TPGMM-LQR for frames that move during the reproduction, by receding horizon.
    ///
    /// The reproduction has the model's `steps` ticks, tick `i` at progress `i / (steps - 1)`
    /// (the time base of [`TpGmm::reproduce`]). At tick 0 and every `replan_every` ticks after,
    /// `frames_at(i, poses)` gives the frame poses of tick `i` (only those: nothing of where the
    /// frames will go), the GMR reference for the remaining ticks is recomputed from the world
    /// GMM of those poses (with the start frame where the reproduction started), and the LQR
    /// is re-solved over the remaining horizon; until the next re-plan the state follows that
    /// plan's feedback law `u = k_i - K_i x`. The plan assumes the frames stay where they were
    /// last seen. `poses` holds the model's number of task frames and the last poses written
    /// (identity poses before tick 0).
    ///
    /// With poses that never change this is [`TpGmm::reproduce`] with [`Reproduction::Lqr`]
    /// (up to rounding: the GMR of each re-plan is [`gaussian::ScalarGmr`]), whatever
    /// `replan_every`: the tail of the backward Riccati pass does not depend on the steps
    /// before it, so re-planning from a state on the optimal trajectory continues it.
    pub fn reproduce_moving(
        &self,
        start: &Vector3<f64>,
        mut frames_at: impl FnMut(usize, &mut [Pose]),
        replan_every: usize,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        if replan_every == 0 {
            return Err(BaselineError::Config {
                field: "replan_every",
                value: "0".into(),
                expected: "at least 1 tick",
            });
        }
        let (dim, n) = (self.dim, self.steps);
        if n < 2 {
            return Err(BaselineError::InvalidModel(format!("steps = {n} (expected >= 2)")));
        }
        let (a, b) = lqr::double_integrator(dim, 1.0 / (n - 1) as f64);
        let r = self.control_weight();
        let mut poses = vec![Pose::identity(); self.frames];
        let mut x = self.rest_state(start);
        let mut states = Vec::with_capacity(n);
        let mut law: Option<(usize, lqr::LqrPlan)> = None;
        for i in 0..n - 1 {
            if i % replan_every == 0 || law.is_none() {
                frames_at(i, &mut poses);
                let reference = self.reference_tail(start, &poses, i)?;
                let q = self.state_weights(&reference)?;
                law = Some((i, lqr::plan(&a, &b, &q, &reference.mean, &r)?));
            }
            let u = law
                .as_ref()
                .and_then(|(from, plan)| plan.control(i - from, &x))
                .ok_or_else(|| BaselineError::Internal(format!("no LQR control at tick {i}")))?;
            let next = &a * &x + &b * &u;
            states.push(to_point(&x, dim));
            x = next;
        }
        states.push(to_point(&x, dim));
        Ok(states)
    }

    /// The reference of [`TpGmm::reference`] over the model's `steps`, from step `from` on,
    /// with the GMR prepared once for the whole tail ([`gaussian::ScalarGmr`]).
    fn reference_tail(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        from: usize,
    ) -> Result<Reference, BaselineError> {
        let (priors, world) = self.world_gmm(start, frames)?;
        let gmr = gaussian::ScalarGmr::new(&priors, &world)?;
        let n = self.steps;
        let mut out = Reference {
            progress: Vec::with_capacity(n - from),
            mean: Vec::with_capacity(n - from),
            cov: Vec::with_capacity(n - from),
        };
        for j in from..n {
            let t = j as f64 / (n - 1) as f64;
            let g = gmr.at(t)?;
            out.progress.push(t);
            out.mean.push(g.mean);
            out.cov.push(g.cov);
        }
        Ok(out)
    }

    /// LQR state weights: the precision of the GMR position (or of `[x, v]`) per step.
    fn state_weights(&self, reference: &Reference) -> Result<Vec<DMatrix<f64>>, BaselineError> {
        let dim = self.dim;
        reference
            .cov
            .iter()
            .enumerate()
            .map(|(i, c)| {
                if !self.track_velocity {
                    let cx = c.view((0, 0), (dim, dim)).into_owned();
                    let p = gaussian::spd_inverse(&cx, &format!("GMR covariance at step {i}"))?;
                    let mut q = DMatrix::zeros(2 * dim, 2 * dim);
                    q.view_mut((0, 0), (dim, dim)).copy_from(&p);
                    Ok(q)
                } else {
                    gaussian::spd_inverse(c, &format!("GMR covariance at step {i}"))
                }
            })
            .collect()
    }

    /// LQR control weight (see the module notes).
    fn control_weight(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dim, self.dim) * (self.control_cost / self.position_scale)
    }

    /// The state `[start, 0]`.
    fn rest_state(&self, start: &Vector3<f64>) -> DVector<f64> {
        let mut x0 = DVector::zeros(2 * self.dim);
        for c in 0..self.dim {
            x0[c] = start[c];
        }
        x0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Task, generate};

    fn fitted(task: Task) -> (TpGmm, crate::synth::TaskSet) {
        let set = generate(task, 10, 2, 7).unwrap();
        (TpGmm::fit(&set.train, &TpGmmConfig::default()).unwrap(), set)
    }

    #[test]
    fn receding_horizon_with_frames_at_rest_is_the_one_shot_reproduction() {
        let (gmm, set) = fitted(Task::TwoFrame);
        let d = &set.test[0];
        let start = d.positions()[0];
        let once = gmm.reproduce(&start, d.frames(), Reproduction::Lqr).unwrap();
        let scale = once.iter().map(|p| p.norm()).fold(0.0, f64::max);
        for every in [1, 7, gmm.steps() + 3] {
            let mut ticks = Vec::new();
            let at_rest = |i: usize, poses: &mut [Pose]| {
                ticks.push(i);
                poses.copy_from_slice(d.frames());
            };
            let moving = gmm.reproduce_moving(&start, at_rest, every).unwrap();
            assert_eq!(moving.len(), once.len());
            let worst = moving.iter().zip(&once).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
            assert!(worst <= 1e-9 * scale, "every {every}: {worst:e}");
            // The poses are asked for at the re-planning ticks only, in order.
            let expect: Vec<usize> = (0..gmm.steps() - 1).step_by(every).collect();
            assert_eq!(ticks, expect);
        }
        assert!(matches!(
            gmm.reproduce_moving(&start, |_, _| {}, 0),
            Err(BaselineError::Config { field: "replan_every", .. })
        ));
    }

    #[test]
    fn receding_horizon_follows_a_moving_frame_that_the_one_shot_plan_misses() {
        let (gmm, set) = fitted(Task::TwoFrame);
        let last = (gmm.steps() - 1) as f64;
        for (d, shift) in
            set.test.iter().zip([Vector3::new(3.0, -2.0, 0.0), Vector3::new(-4.0, 0.0, 0.0)])
        {
            let start = d.positions()[0];
            // Frame 2 slides by `shift` and turns by 0.5 rad over the first 80 % of the
            // progress, then rests.
            let moved = |t: f64| {
                let s = (t / 0.8).min(1.0);
                let mut f = d.frames().to_vec();
                f[1].translation += shift * s;
                f[1].rotation =
                    nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5 * s)
                        * f[1].rotation;
                f
            };
            let rest = moved(1.0);
            let goal = rest[1].translation;
            // Planned once with the poses of tick 0: ends where the frame was, not where it is.
            let frozen = gmm.reproduce(&start, d.frames(), Reproduction::Lqr).unwrap();
            let missed = (frozen[frozen.len() - 1] - goal).norm();
            assert!(missed > 2.0, "{missed}");
            let follow =
                |i: usize, poses: &mut [Pose]| poses.copy_from_slice(&moved(i as f64 / last));
            let path = gmm.reproduce_moving(&start, follow, 5).unwrap();
            let reached = (path[path.len() - 1] - goal).norm();
            // Planned once with the final poses known from the start (not allowed, but the
            // yardstick of how well this model can do on that configuration).
            let oracle = gmm.reproduce(&start, &rest, Reproduction::Lqr).unwrap();
            let oracle = (oracle[oracle.len() - 1] - goal).norm();
            assert!(reached < 0.2 * set.tolerance, "{reached} (frozen {missed})");
            assert!((reached - oracle).abs() < 0.1 * set.tolerance, "{reached} vs {oracle}");
        }
    }

    #[test]
    fn bad_poses_mid_reproduction_are_refused() {
        let (gmm, set) = fitted(Task::TwoFrame);
        let d = &set.test[0];
        let bad = |i: usize, poses: &mut [Pose]| {
            poses.copy_from_slice(d.frames());
            if i >= 10 {
                poses[1].translation.x = f64::NAN;
            }
        };
        let e = gmm.reproduce_moving(&d.positions()[0], bad, 5).unwrap_err();
        assert!(matches!(e, BaselineError::NonFinite { .. }), "{e}");
    }
}
