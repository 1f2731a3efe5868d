"""Python as numpy users expect: batch rollouts, frames as matrices / (A, b) / Rotation, and
a per-frame query of the local GPs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ticks_during

import tpgp


def planar_matrix(pose):
    """[x, y, yaw] as a 3x3 homogeneous matrix."""
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


class FakeRotation:
    """What tpgp reads of a scipy Rotation: as_matrix() and as_quat() (scalar last)."""

    def __init__(self, matrix):
        self.matrix = np.asarray(matrix, dtype=float)

    def as_matrix(self):
        return self.matrix

    def as_quat(self):  # pragma: no cover - only its presence is checked
        raise NotImplementedError


def test_frames_as_matrices_and_pairs(trained, two_frame_set):
    d = two_frame_set.test[0]
    start, poses = d.positions[0], d.frame_poses
    ref = trained.rollout(start, poses).positions
    mats = [planar_matrix(p) for p in poses]
    pairs = [(m[:2, :2], m[:2, 2]) for m in mats]
    spatial = []  # a planar pose as a 4x4 matrix and as (3x3 rotation, 3-vector)
    for m in mats:
        h = np.eye(4)
        h[:2, :2], h[:2, 3] = m[:2, :2], m[:2, 2]
        spatial.append(h)
    rotations = [(FakeRotation(h[:3, :3]), h[:3, 3]) for h in spatial]
    for frames in (
        np.stack(mats),
        mats,
        pairs,
        {"frame2": pairs[1], "frame1": mats[0]},
        spatial,
        rotations,
    ):
        np.testing.assert_allclose(trained.rollout(start, frames).positions, ref, atol=1e-9)
    with pytest.raises(ValueError, match=r"frames\[0\]: not a rotation matrix"):
        trained.rollout(start, [(2.0 * pairs[0][0], pairs[0][1]), pairs[1]])
    tilted = spatial[0].copy()
    tilted[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # 90 degrees about x: not planar
    with pytest.raises(ValueError, match=r"frames\[0\]: the model is 2D but this pose is not planar"):
        trained.rollout(start, [tilted, spatial[1]])
    bad_last_row = mats[0].copy()
    bad_last_row[2, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        trained.rollout(start, [bad_last_row, mats[1]])


def test_scipy_rotation_when_installed(trained, two_frame_set):
    rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    d = two_frame_set.test[0]
    start, poses = d.positions[0], d.frame_poses
    frames = [(rotation.from_euler("z", p[2]), [p[0], p[1], 0.0]) for p in poses]
    np.testing.assert_allclose(trained.rollout(start, frames).positions, trained.rollout(start, poses).positions, atol=1e-9)


def test_rollout_batch_matches_one_by_one(trained, two_frame_set):
    tests = two_frame_set.test
    starts = np.stack([d.positions[0] for d in tests])
    per_start = [d.frames for d in tests]
    batch = trained.rollout_batch(starts, per_start, max_steps=60)
    assert len(batch) == len(tests)
    for d, r in zip(tests, batch):
        np.testing.assert_array_equal(r.positions, trained.rollout(d.positions[0], d.frames, max_steps=60).positions)
    # Per-start frames as one (n, m, 3) array; shared frames for every start.
    stacked = trained.rollout_batch(starts, np.stack([d.frame_poses for d in tests]), max_steps=60)
    for a, b in zip(stacked, batch):
        np.testing.assert_array_equal(a.positions, b.positions)
    shared = trained.rollout_batch(starts, tests[0].frames, max_steps=60)
    for s, r in zip(starts, shared):
        np.testing.assert_array_equal(r.positions, trained.rollout(s, tests[0].frames, max_steps=60).positions)
    with pytest.raises(ValueError, match=r"starts: expected a \(T, 2\) float array"):
        trained.rollout_batch(np.zeros((3, 3)), tests[0].frames)
    with pytest.raises(ValueError, match=r"frames\[1\]: missing frame 'frame2'"):
        trained.rollout_batch(starts[:2], [tests[0].frames, {"frame1": tests[0].frame_poses[0]}])


def test_rollout_batch_releases_the_gil(trained, two_frame_set):
    d = two_frame_set.test[0]
    starts = np.repeat(d.positions[:1], 500, axis=0)
    ticks, rollouts = ticks_during(lambda: trained.rollout_batch(starts, d.frames))
    assert len(rollouts) == 500
    assert ticks > 0


def test_predict_matches_the_step(trained, two_frame_set):
    d = two_frame_set.test[0]
    # With a frame at the origin, world and frame coordinates agree: the policy's per-frame
    # variance is the square of predict's std at the same position and progress.
    identity = {"frame1": [0.0, 0.0, 0.0], "frame2": [0.0, 0.0, 0.0]}
    x = d.positions[::10]
    for frame in ("frame1", 1):
        mean, std = trained.predict(frame, x, phi=0.3, return_std=True)
        assert mean.shape == (len(x), 2) and std.shape == (len(x),)
        index = frame if isinstance(frame, int) else trained.frame_names.index(frame)
        policy = trained.policy()
        for p, s in zip(x, std):
            policy.reset(phi=0.3)
            step = policy.step(p, identity)
            np.testing.assert_allclose(step.variance[index], s**2, rtol=1e-6, atol=1e-14)
        np.testing.assert_array_equal(trained.predict(frame, x, phi=np.full(len(x), 0.3)), mean)
    # Far from every training point the GP knows less than at the frame's origin, where every
    # demonstration passes at some progress.
    phis = np.linspace(0.0, 1.0, 21)
    _, near = trained.predict("frame1", np.zeros((len(phis), 2)), phis, return_std=True)
    _, far = trained.predict("frame1", [[500.0, 500.0]], 0.5, return_std=True)
    assert far[0] > 2 * near.min()
    with pytest.raises(ValueError, match="frame: unknown frame name 'cup'"):
        trained.predict("cup", x, 0.5)
    with pytest.raises(ValueError, match=r"phi: expected a \(3,\) float array"):
        trained.predict(0, x[:3], [0.1, 0.2])


def test_provenance_of_a_python_model(trained):
    p = trained.provenance
    assert p["tpgp_version"] == tpgp.__version__
    assert p["sources"] == []
    assert p["config"]["phi_grid"] == 50  # FAST_CONFIG's
    assert tpgp.Model.from_json(trained.to_json()).provenance == p
