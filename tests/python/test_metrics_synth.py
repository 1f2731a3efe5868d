"""tpgp.metrics against brute force in numpy, and tpgp.synth task sets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import tpgp
from tpgp import metrics


def frechet_brute(a, b):
    """Discrete Frechet distance by the textbook recursion."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    c = np.full(d.shape, np.inf)
    for i, j in itertools.product(range(len(a)), range(len(b))):
        if i == 0 and j == 0:
            prev = 0.0
        else:
            prev = min(
                c[i - 1, j] if i > 0 else np.inf,
                c[i, j - 1] if j > 0 else np.inf,
                c[i - 1, j - 1] if i > 0 and j > 0 else np.inf,
            )
        c[i, j] = max(prev, d[i, j])
    return c[-1, -1]


def test_frechet_matches_brute_force():
    rng = np.random.default_rng(3)
    for dim in (2, 3):
        a = rng.normal(size=(9, dim))
        b = rng.normal(size=(7, dim))
        assert metrics.frechet(a, b) == pytest.approx(frechet_brute(a, b), rel=1e-12)
    with pytest.raises(ValueError, match=r"b: expected a \(T, 2\) float array, got shape \(4, 3\)"):
        metrics.frechet(np.zeros((3, 2)), np.zeros((4, 3)))


def test_goal_distances_and_success():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    goals = np.array([[2.0, 1.0], [0.0, -0.5]])
    np.testing.assert_allclose(metrics.goal_distances(path, goals), [1.0, 0.5])
    # Goals given as poses: their origins count, yaw is ignored.
    poses = {"a": [2.0, 1.0, 0.7], "b": [0.0, -0.5, -2.0]}
    np.testing.assert_allclose(metrics.goal_distances(path, poses), [1.0, 0.5])
    np.testing.assert_allclose(metrics.goal_distances(path, np.array(list(poses.values()))), [1.0, 0.5])
    # Ordered: goal b is reached (sample 0) before goal a (sample 2), not after.
    assert metrics.success(path, goals[::-1], 1.0)
    assert not metrics.success(path, goals, 1.0)
    assert not metrics.success(path, goals[::-1], 0.4)
    with pytest.raises(ValueError, match="tol: expected a finite tolerance"):
        metrics.success(path, goals, -1.0)
    with pytest.raises(ValueError, match=r"frames: expected an \(m, 2\) array of goal points"):
        metrics.goal_distances(path, np.zeros((2, 5)))


def test_mann_whitney():
    r = metrics.mann_whitney_u([1, 2, 3], [4, 5, 6])
    assert r["u"] == 0.0 and r["exact"]
    assert r["p_less"] == pytest.approx(0.05, abs=1e-15)  # 1 / C(6, 3)
    # An empty sample or a NaN has no p-value (it used to come back as p = 1).
    with pytest.raises(ValueError, match=r"a: expected at least one value, none NaN, got an empty"):
        metrics.mann_whitney_u([], [4, 5, 6])
    with pytest.raises(ValueError, match=r"b: expected at least one value, none NaN, got a NaN"):
        metrics.mann_whitney_u([1, 2], [4, float("nan")])


def test_synth_is_deterministic_and_valid():
    a = tpgp.synth("two_frame", n_train=3, n_test=2, seed=7)
    b = tpgp.synth("two_frame", n_train=3, n_test=2, seed=7)
    assert a.task == "two_frame" and a.dim == 2 and a.frame_names == ["frame1", "frame2"]
    assert len(a.train) == 3 and len(a.test) == 2
    for x, y in zip(a.train, b.train):
        np.testing.assert_array_equal(x.positions, y.positions)
    for d in a.train + a.test:
        goals = a.world_goals(d.frames)
        assert goals.shape == (2, 2)
        np.testing.assert_allclose(goals, d.frame_poses[:, :2])  # goals are the frame origins
        assert metrics.success(d.positions, goals, a.tolerance)
    pp = tpgp.synth("pick_place", n_train=1, n_test=0, seed=1)
    d = pp.train[0]
    assert d.dim == 3 and d.orientations.shape == (len(d), 4) and d.gripper.shape == (len(d),)
    with pytest.raises(tpgp.TpgpError, match="unknown task"):
        tpgp.synth("juggling")
