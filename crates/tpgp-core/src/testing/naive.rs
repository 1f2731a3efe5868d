//! A straightforward step straight from the [`Model`]: no precomputation, a full scan of all N
//! training points for phi_corr. It is the reference the tests compare
//! [`crate::policy::Policy::step`] with, and the baseline of `tpgp bench step`.

// Index loops on purpose: this reads like the formulas it checks.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector, Vector3};

use crate::model::Model;
use crate::policy::{StepError, StepInput};

/// Everything [`step_naive`] computes.
#[derive(Debug, Clone, PartialEq)]
pub struct NaiveStep {
    /// Displacement in the world frame.
    pub displacement: Vector3<f64>,
    /// New phi.
    pub phi: f64,
    /// Relevance weights.
    pub alpha: Vec<f64>,
    /// Latent variance per frame.
    pub variance: Vec<f64>,
    /// Spatial variance gradient per frame (padded to 3).
    pub grad: Vec<[f64; 3]>,
    /// Mean displacement per frame, frame-local (padded to 3).
    pub mean: Vec<[f64; 3]>,
    /// phi_corr per frame.
    pub phi_corr: Vec<f64>,
    /// The k_corr most correlated training indices per frame, nearest first.
    pub neighbours: Vec<Vec<usize>>,
    /// Nearest training index in the most relevant frame.
    pub nearest: usize,
    /// Blended predictive standard deviation.
    pub std: f64,
    /// Blended variance above the documented share of the blended prior.
    pub out_of_distribution: bool,
    /// Commanded orientation.
    pub orientation: Option<[f64; 4]>,
    /// Gripper command.
    pub gripper: Option<f64>,
    /// Whether the phase gate held phi this step (`Some(true)`), let go of a goal the step
    /// did not close in on (`Some(false)`), or no gate was reached (`None`).
    pub gate: Option<bool>,
}

/// One step computed the obvious way, following the seven parts of the
/// [policy's documentation](crate::policy) literally.
///
/// `model` must be one [`crate::policy::Policy::new`] accepts (this helper does not validate it and
/// may panic otherwise); input is checked for finiteness and frame count.
pub fn step_naive(model: &Model, input: &StepInput<'_>) -> Result<NaiveStep, StepError> {
    step_naive_with(model, input, model.grid_period(), None)
}

/// [`step_naive`] for a control period `dt` (s) and the previous gripper command (what the
/// policy reads from the output it is given).
pub fn step_naive_with(
    model: &Model,
    input: &StepInput<'_>,
    dt: f64,
    previous_gripper: Option<f64>,
) -> Result<NaiveStep, StepError> {
    let dim = model.dim;
    let frames = model.frames();
    if input.frames.len() != frames {
        return Err(StepError::WrongFrameCount { expected: frames, got: input.frames.len() });
    }
    if let Some((axis, &value)) = input.position.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(StepError::NonFinitePosition { axis, value });
    }
    if !input.phi.is_finite() {
        return Err(StepError::NonFinitePhi { value: input.phi });
    }
    let phi = input.phi.clamp(0.0, 1.0);
    let g = model.gains;
    let c_phi = model.c_phi();
    let tick = dt / model.grid_period();
    let n_train = model.train_points();
    let mut alpha = vec![0.0; frames];
    model.classifier.weights(phi, &mut alpha);

    let mut out = NaiveStep {
        displacement: Vector3::zeros(),
        phi: 0.0,
        alpha: alpha.clone(),
        variance: Vec::new(),
        grad: Vec::new(),
        mean: Vec::new(),
        phi_corr: Vec::new(),
        neighbours: Vec::new(),
        nearest: 0,
        std: 0.0,
        out_of_distribution: false,
        orientation: None,
        gripper: None,
        gate: None,
    };
    let mut dphi_sum = 0.0;
    let mut world_d = Vec::with_capacity(frames);
    for m in 0..frames {
        let lp = &model.local_policies[m];
        let gp = &lp.gp;
        let pose = &input.frames[m];
        let local = pose.point_to_local(&input.position);
        let d = dim + 1;
        let mut x = vec![0.0; d];
        for i in 0..dim {
            x[i] = local[i];
        }
        x[dim] = phi;

        let nz = gp.inducing.len() / d;
        let mut k = vec![0.0; nz];
        for j in 0..nz {
            let mut r2 = 0.0;
            for c in 0..d {
                let diff = x[c] - gp.inducing[j * d + c];
                r2 += diff * diff / (gp.lengthscales[c] * gp.lengthscales[c]);
            }
            k[j] = gp.signal_var * (-0.5 * r2).exp();
        }
        let mut mean = [0.0; 3];
        for o in 0..dim {
            let mut s = 0.0;
            for j in 0..nz {
                s += k[j] * gp.weights[j * dim + o];
            }
            mean[o] = gp.output_scale * s;
        }
        // w_l = sum_j k_j Q_jl
        let mut w = vec![0.0; nz];
        for l in 0..nz {
            let mut s = 0.0;
            for j in 0..nz {
                s += k[j] * gp.var_matrix[j * nz + l];
            }
            w[l] = s;
        }
        let mut kqk = 0.0;
        for l in 0..nz {
            kqk += k[l] * w[l];
        }
        let os2 = gp.output_scale * gp.output_scale;
        let var = (os2 * (gp.signal_var - kqk)).max(0.0);
        let mut grad = [0.0; 3];
        for i in 0..dim {
            let l2 = gp.lengthscales[i] * gp.lengthscales[i];
            let mut s = 0.0;
            for l in 0..nz {
                let dk = -k[l] * (x[i] - gp.inducing[l * d + i]) / l2;
                s += w[l] * dk;
            }
            grad[i] = -2.0 * os2 * s;
        }
        if let Some(mf) = &lp.mean {
            // m(x, phi) = sum_b h_b(phi) W_b [x; 1], written out with every hat function.
            let kn = mf.knots;
            let s = phi.clamp(0.0, 1.0) * (kn - 1) as f64;
            for b in 0..kn {
                let h = (1.0 - (s - b as f64).abs()).max(0.0);
                for o in 0..dim {
                    let w = &mf.weights[(b * dim + o) * d..(b * dim + o + 1) * d];
                    let mut lin = w[dim];
                    for c in 0..dim {
                        lin += w[c] * x[c];
                    }
                    mean[o] += h * lin;
                }
            }
        }
        let c = grad[..dim].iter().fold(0.0f64, |c, v| c.max(v.abs()));
        let mut v = [0.0; 3];
        if c.is_finite() && c > 1e-300 {
            let h: Vec<f64> = grad[..dim].iter().map(|gi| gi / c).collect();
            let norm = h.iter().map(|hi| hi * hi).sum::<f64>().sqrt();
            for i in 0..dim {
                // Eq. 10 on the variance above the floor's share of the prior, os^2 s^2.
                let excess = (var - g.variance_floor * os2 * gp.signal_var).max(0.0);
                // Faded out over the last share of the phase, written out on its own.
                let share = if g.variance_fade > 0.0 && phi > 1.0 - g.variance_fade {
                    (1.0 - phi) / g.variance_fade
                } else {
                    1.0
                };
                let length =
                    (g.p_v * share * excess.sqrt()).min(model.speed_limit() * model.grid_period());
                v[i] = -length * h[i] / norm;
            }
        }
        let mut local_d = Vector3::new(mean[0] + v[0], mean[1] + v[1], mean[2] + v[2]);
        if g.hold_at_end && phi == 1.0 {
            // Once the skill is over only the attractor acts.
            local_d = Vector3::zeros();
        }
        world_d.push(pose.vector_to_world(&local_d));

        // Full scan in lengthscale-scaled space, sorted by (distance, index).
        let xs: Vec<f64> = (0..d).map(|c| x[c] / gp.lengthscales[c]).collect();
        let n = lp.inputs.len() / d;
        let mut all: Vec<(f64, usize)> = (0..n)
            .map(|row| {
                let mut r2 = 0.0;
                for c in 0..d {
                    let diff = xs[c] - lp.inputs[row * d + c] / gp.lengthscales[c];
                    r2 += diff * diff;
                }
                (r2, row)
            })
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let kk = g.k_corr.min(n);
        let chosen: Vec<usize> = all[..kk].iter().map(|p| p.1).collect();
        let mut sum = 0.0;
        for &row in &chosen {
            sum += lp.inputs[row * d + dim];
        }
        let phi_corr = sum / kk as f64;

        out.variance.push(var);
        out.grad.push(grad);
        out.mean.push(mean);
        out.phi_corr.push(phi_corr);
        out.neighbours.push(chosen);
    }
    if g.confidence > 0.0 {
        // alpha_m (S_m / Sigma_m)^beta, renormalised (the variance floored at S_m / cap, or
        // 1e-12 S_m without a cap).
        let mut w: Vec<f64> = (0..frames)
            .map(|m| {
                let gp = &model.local_policies[m].gp;
                let prior = gp.output_scale * gp.output_scale * gp.signal_var;
                let floor =
                    if g.confidence_cap > 0.0 { prior / g.confidence_cap } else { prior * 1e-12 };
                alpha[m] * (prior / out.variance[m].max(floor)).powf(g.confidence)
            })
            .collect();
        let total: f64 = w.iter().sum();
        for v in &mut w {
            *v /= total;
        }
        alpha = w;
        out.alpha = alpha.clone();
    }
    for m in 0..frames {
        out.displacement += alpha[m] * world_d[m];
        let raw = g.p_phi * (out.phi_corr[m] - phi);
        let least = g.min_progress - 1.0;
        let vote = if g.monotone_phi && raw < least { least } else { raw };
        dphi_sum += alpha[m] * c_phi * vote;
    }
    out.displacement *= tick;
    let free_phi = (phi + tick * (c_phi + dphi_sum)).clamp(0.0, 1.0);
    let blended = out.displacement;
    // The attractor's terms for a step to `next_phi`, then the plane and the speed limit.
    let finish = |blended: Vector3<f64>, next_phi: f64| -> Vector3<f64> {
        let mut d = blended;
        let floor = g.relevance_floor;
        let a = model.attractor.as_ref();
        let found =
            a.and_then(|a| Some((a, attractor_target(a, input.frames, phi, &alpha, floor)?)));
        if let Some((a, target)) = found {
            if g.feedforward > 0.0 {
                if let Some(next) = attractor_target(a, input.frames, next_phi, &alpha, floor) {
                    // The target's motion less its projection on the GPs' step.
                    let m = next - target;
                    let dd = blended.dot(&blended);
                    if dd > 0.0 {
                        d += g.feedforward * (m - (m.dot(&blended) / dd) * blended);
                    }
                }
            }
            d += g.pull * tick * (target - input.position);
        }
        if dim == 2 {
            d.z = 0.0;
        }
        let limit = model.speed_limit() * dt;
        if d.norm() > limit { d.normalize() * limit } else { d }
    };
    out.phi = free_phi;
    out.displacement = finish(blended, free_phi);
    let on = g.gate > 0.0 && g.min_progress > 0.0 && g.pull > 0.0;
    let gate = model.attractor.as_ref().filter(|_| on);
    if let Some((held, goal)) = gate.and_then(|a| naive_gate(model, a, input, phi, free_phi)) {
        // Held while the step closes in on the goal at min_progress times the pull's rate; the
        // GPs' step loses its component away from the goal.
        let mut to_goal = goal - input.position;
        if dim == 2 {
            to_goal.z = 0.0;
        }
        let u = to_goal.normalize();
        let retreat = blended.dot(&u).min(0.0);
        let d = finish(blended - retreat * u, held);
        let closing = to_goal.dot(&d) / to_goal.norm();
        let kept = closing >= g.min_progress * g.pull * tick * to_goal.norm();
        if kept {
            out.phi = held;
            out.displacement = d;
        }
        out.gate = Some(kept);
    }
    let mut var = 0.0;
    let mut prior = 0.0;
    for m in 0..frames {
        let gp = &model.local_policies[m].gp;
        var += alpha[m] * out.variance[m];
        prior += alpha[m] * gp.output_scale * gp.output_scale * gp.signal_var;
    }
    out.std = var.sqrt();
    out.out_of_distribution = var > crate::policy::OUT_OF_DISTRIBUTION_SHARE * prior;
    let mut best = 0;
    for m in 1..frames {
        if alpha[m] > alpha[best] {
            best = m;
        }
    }
    out.nearest = out.neighbours[best][0];
    if let Some(o) = &model.auxiliary.orientations {
        out.orientation = Some(naive_orientation(o, n_train, input, &alpha, &out.neighbours));
    }
    if let Some(gr) = &model.auxiliary.gripper {
        let lo = gr.iter().copied().fold(f64::MAX, f64::min);
        let hi = gr.iter().copied().fold(f64::MIN, f64::max);
        let mut vote = 0.0;
        for m in 0..frames {
            let chosen = &out.neighbours[m];
            let mean = chosen.iter().map(|&i| gr[i]).sum::<f64>() / chosen.len() as f64;
            vote += alpha[m] * mean;
        }
        out.gripper = Some(if hi <= lo {
            lo
        } else {
            let u = (vote - lo) / (hi - lo);
            let closed = previous_gripper.map_or(u >= 0.5, |p| p == hi);
            let h = crate::policy::GRIPPER_HYSTERESIS;
            if (closed && u > 0.5 - h) || (!closed && u > 0.5 + h) { hi } else { lo }
        });
    }
    Ok(out)
}

/// The phase gate written out: per frame its tightest knot (smallest covariance trace, first
/// on ties), a gate where the classifier gives the frame more than half the weight at that
/// knot's phi. The gate of lowest phi that the step from `phi` to `next` reaches or crosses
/// while the robot is farther than `gate` RMS radii from the knot's mean holds phi at the
/// knot's phi; returns that phi and the goal in the world.
fn naive_gate(
    model: &Model,
    a: &crate::attractor::Attractor,
    input: &StepInput<'_>,
    phi: f64,
    next: f64,
) -> Option<(f64, Vector3<f64>)> {
    let (dim, knots) = (model.dim, a.knots);
    let mut found: Option<(f64, Vector3<f64>)> = None;
    for (m, fg) in a.frames.iter().enumerate() {
        let trace =
            |k: usize| -> f64 { (0..dim).map(|i| fg.cov[k * dim * dim + i * dim + i]).sum() };
        let mut best: Option<usize> = None;
        for k in 0..knots {
            if fg.informative[k] && best.is_none_or(|b| trace(k) < trace(b)) {
                best = Some(k);
            }
        }
        let Some(k) = best else { continue };
        let knot_phi = k as f64 / (knots - 1) as f64;
        let mut w = vec![0.0; model.frames()];
        model.classifier.weights(knot_phi, &mut w);
        let mut local = Vector3::zeros();
        for i in 0..dim {
            local[i] = fg.mean[k * dim + i];
        }
        let goal = input.frames[m].point_to_world(&local);
        let gap = (0..dim).map(|i| (input.position[i] - goal[i]).powi(2)).sum::<f64>().sqrt();
        let far = gap > model.gains.gate * trace(k).sqrt();
        let crossed = phi <= knot_phi && knot_phi < next;
        if w[m] > 0.5 && far && crossed && found.is_none_or(|(f, _)| knot_phi < f) {
            // (A goal at phi 1 is never crossed: phi ends there.)
            found = Some((knot_phi, goal));
        }
    }
    found
}

/// The orientation blend written with nalgebra's quaternions: per frame the sign-aligned mean
/// of the neighbours' frame-relative orientations (length = their consistency), rotated to the
/// world; then the frames' means, sign-aligned to the one of largest weight alpha x
/// consistency, weighted by it and normalised.
fn naive_orientation(
    o: &[[f64; 4]],
    n: usize,
    input: &StepInput<'_>,
    alpha: &[f64],
    neighbours: &[Vec<usize>],
) -> [f64; 4] {
    use nalgebra::Quaternion;
    let quat = |q: [f64; 4]| Quaternion::new(q[3], q[0], q[1], q[2]);
    let mut per_frame: Vec<(Quaternion<f64>, f64)> = Vec::new();
    for (m, chosen) in neighbours.iter().enumerate() {
        let first = quat(o[m * n + chosen[0]]);
        let mut sum = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        for &i in chosen {
            let q = quat(o[m * n + i]);
            sum += if q.dot(&first) < 0.0 { -q } else { q };
        }
        let world = input.frames[m].rotation.into_inner() * (sum / sum.norm());
        per_frame.push((world, sum.norm() / chosen.len() as f64));
    }
    let weight: Vec<f64> = per_frame.iter().zip(alpha).map(|((_, c), a)| a * c).collect();
    let mut lead = 0;
    for m in 1..weight.len() {
        if weight[m] > weight[lead] {
            lead = m;
        }
    }
    let reference = per_frame[lead].0;
    let mut sum = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    for ((q, _), w) in per_frame.iter().zip(&weight) {
        sum += if q.dot(&reference) < 0.0 { -q * *w } else { q * *w };
    }
    let q = sum / sum.norm();
    [q.i, q.j, q.k, q.w]
}

/// The attractor's target (precisions scaled by the relevance weights, raised to the floor if
/// any) computed the plain way, every step from the stored means and covariances: each knot's
/// covariance inverted and the product of Gaussians solved with dynamically sized Cholesky
/// factors (the real-time step inverts once at load, in fixed-size 3 x 3 arithmetic, and
/// interpolates the inverses). `None` where no frame has data.
fn attractor_target(
    a: &crate::attractor::Attractor,
    frames: &[crate::Pose],
    phi: f64,
    alpha: &[f64],
    relevance_floor: f64,
) -> Option<Vector3<f64>> {
    let dim = a.dim;
    let (b, w0, w1) = crate::mean::hats(a.knots, phi);
    let mut lam = DMatrix::<f64>::zeros(dim, dim);
    let mut eta = DVector::<f64>::zeros(dim);
    for ((g, pose), rel) in a.frames.iter().zip(frames).zip(alpha) {
        for (k, w) in [(b, w0), (b + 1, w1)] {
            let w = w * rel.max(relevance_floor);
            if !g.informative[k] {
                continue;
            }
            let cov = DMatrix::from_row_slice(dim, dim, &g.cov[k * dim * dim..(k + 1) * dim * dim]);
            let mean = DVector::from_row_slice(&g.mean[k * dim..(k + 1) * dim]);
            let Some(p) = cov.cholesky().map(|c| c.inverse()) else { continue };
            let r = pose.rotation.to_rotation_matrix().into_inner();
            let r = r.view((0, 0), (dim, dim)).clone_owned();
            let origin = DVector::from_row_slice(&pose.translation.as_slice()[..dim]);
            let pw = &r * &p * r.transpose();
            eta += w * (&r * (&p * mean) + &pw * origin);
            lam += w * pw;
        }
    }
    let x = lam.cholesky()?.solve(&eta);
    let mut t = Vector3::zeros();
    for i in 0..dim {
        t[i] = x[i];
    }
    t.iter().all(|v| v.is_finite()).then_some(t)
}
