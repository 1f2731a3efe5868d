"""model.policy(): the real-time step from Python agrees with model.rollout."""

from __future__ import annotations

import numpy as np
import pytest

import tpgp


def policy_loop(policy, start, frames, steps):
    """Step like a controller: measured position in, displacement out."""
    policy.reset()
    position = np.array(start, dtype=float)
    rows = []
    for _ in range(steps):
        phi_before = policy.phi
        s = policy.step(position, frames)
        rows.append((position.copy(), phi_before, s.alpha, s.variance))
        position = position + s.displacement
    return rows, position


def test_policy_steps_match_rollout_rows(trained, two_frame_set):
    """Fed each rollout row's position and phi, policy.step gives that row's next state.

    (Measured: displacements agree to about 3e-11, alpha exactly, phi to 1e-17; the real-time step
    and the rollout's reference step evaluate the same formulas in a different order.)
    """
    policy = trained.policy()
    assert policy.dim == 2 and policy.frame_names == trained.frame_names and policy.phi == 0.0
    for d in two_frame_set.test:
        r = trained.rollout(d.positions[0], d.frames)
        for i in range(r.steps):
            s = policy.step(r.positions[i], d.frame_poses, phi=r.phi[i])
            np.testing.assert_allclose(r.positions[i] + s.displacement, r.positions[i + 1], rtol=0, atol=1e-10)
            assert s.phi == pytest.approx(r.phi[i + 1], abs=1e-12)
            np.testing.assert_allclose(s.alpha, r.alpha[i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(s.variance, r.variance[i], rtol=1e-9, atol=1e-15)


def test_policy_loop_matches_rollout(trained, two_frame_set):
    """A closed loop of policy.step (phi kept by the policy) retraces model.rollout.

    The real-time step and the rollout's reference step sum in different orders, so the two
    trajectories drift apart by rounding only (~1e-12 after a hundred steps).
    """
    policy = trained.policy()
    for d in two_frame_set.test:
        r = trained.rollout(d.positions[0], d.frames)
        rows, end = policy_loop(policy, d.positions[0], d.frame_poses, r.steps)
        for i, (p, phi, alpha, variance) in enumerate(rows):
            np.testing.assert_allclose(p, r.positions[i], rtol=0, atol=1e-9)
            assert phi == pytest.approx(r.phi[i], abs=1e-9)
            np.testing.assert_allclose(alpha, r.alpha[i], rtol=0, atol=1e-9)
        np.testing.assert_allclose(end, r.positions[-1], rtol=0, atol=1e-9)
        assert policy.done == (r.phi[-1] >= 1.0)


def test_step_outputs(trained):
    policy = trained.policy()
    frames = {"frame1": [1.0, 2.0, 0.3], "frame2": [-1.0, 0.5, 1.0]}
    s = policy.step([0.1, -0.2], frames)
    assert s.displacement.shape == (2,) and s.displacement.dtype == np.float64
    assert s.alpha.shape == (2,) and s.variance.shape == (2,)
    assert s.alpha.sum() == pytest.approx(1.0, abs=1e-12)
    assert s.phi > 0.0 and policy.phi == s.phi
    assert s.orientation is None and s.gripper is None
    assert "Step(displacement=" in repr(s) and "Policy(dim=2" in repr(policy)
    # phi= steps from a given phi without touching the stored one... and stores the result.
    t = policy.step([0.1, -0.2], frames, phi=0.0)
    policy.reset(0.0)
    u = policy.step([0.1, -0.2], frames)
    np.testing.assert_array_equal(t.displacement, u.displacement)
    assert t.phi == u.phi
    # Input forms agree: list, float32, array frames, reordered dict.
    ref = policy.step(np.array([0.1, -0.2]), frames, phi=0.4)
    for pos, fr in [
        ([0.1, -0.2], np.array([frames["frame1"], frames["frame2"]])),
        ((0.1, -0.2), {"frame2": frames["frame2"], "frame1": frames["frame1"]}),
        (np.array([[0.1, -0.2]]).T[:, 0], [frames["frame1"], frames["frame2"]]),
    ]:
        s = policy.step(pos, fr, phi=0.4)
        np.testing.assert_array_equal(s.displacement, ref.displacement)


def test_step_errors(trained):
    policy = trained.policy()
    frames = {"frame1": [1.0, 2.0, 0.3], "frame2": [-1.0, 0.5, 1.0]}
    with pytest.raises(ValueError, match=r"position: expected a \(2,\) float array, got shape \(3,\)"):
        policy.step([0.0, 0.0, 0.0], frames)
    with pytest.raises(TypeError, match=r"position: expected a \(2,\) float array, got an array of dtype bool"):
        policy.step(np.array([True, False]), frames)
    with pytest.raises(ValueError, match=r"frames: unknown frame name 'cup'"):
        policy.step([0.0, 0.0], {**frames, "cup": [0.0, 0.0, 0.0]})
    with pytest.raises(tpgp.TpgpError, match="position"):
        policy.step([np.nan, 0.0], frames)
    with pytest.raises(tpgp.TpgpError, match="phi"):
        policy.step([0.0, 0.0], frames, phi=np.inf)
    with pytest.raises(tpgp.TpgpError, match="phi is NaN"):
        policy.reset(np.nan)
    # The policy stays usable after errors.
    assert policy.step([0.0, 0.0], frames).phi > 0


def test_3d_model_with_auxiliary_channels():
    """pick_place: 3D poses, orientation and gripper replayed in rollouts and steps."""
    from conftest import FAST_CONFIG

    tasks = tpgp.synth("pick_place", n_train=4, n_test=1, seed=5)
    model = tpgp.train(tasks.train, config=FAST_CONFIG, seed=0)
    assert model.dim == 3 and model.frame_names == ["object", "place"]
    d = tasks.test[0]
    assert d.frame_poses.shape == (2, 7)
    r = model.rollout(d.positions[0], d.frames)
    rows = len(r)
    assert r.positions.shape == (rows, 3)
    assert r.gripper.shape == (rows,) and r.orientations.shape == (rows, 4)
    np.testing.assert_allclose(np.linalg.norm(r.orientations, axis=1), 1.0, atol=1e-12)
    policy = model.policy()
    s = policy.step(d.positions[0], d.frame_poses)
    assert s.displacement.shape == (3,)
    assert s.orientation.shape == (4,) and isinstance(s.gripper, float)
    np.testing.assert_allclose(s.orientation, r.orientations[0], atol=1e-12)
    assert s.gripper == r.gripper[0]
    with pytest.raises(ValueError, match=r"frames\['object'\]: expected a 3D pose \[x, y, z, qx, qy, qz, qw\] \(7 values\), .*got shape \(3,\)"):
        policy.step(d.positions[0], {"object": [0.0, 0.0, 0.0], "place": d.frames["place"]})
