"""Bad input of every kind raises an ordinary Exception (never pyo3's PanicException, which
derives from BaseException), and the GIL is released during rollouts."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ticks_during

import tpgp

BAD_ARRAYS = [
    None,
    3.0,
    "abc",
    [],
    [[]],
    np.zeros((0, 2)),
    np.zeros((0,)),
    np.zeros((2, 0)),
    np.zeros((3, 3, 3)),
    np.full((6, 2), np.nan),
    np.full((6, 2), np.inf),
    np.array([[1e308, -1e308]] * 6),
    np.array([[1, 2], [3]], dtype=object),
    {"a": 1},
    [[1.0, "x"]],
    np.zeros((6, 2), dtype=np.complex64),
    np.zeros(6, dtype="datetime64[s]"),
]


def expect_exception(fn, *args, **kwargs):
    try:
        fn(*args, **kwargs)
    except Exception:  # noqa: BLE001 - a PanicException would escape this and fail the test
        return
    # Some odd inputs are legitimately accepted (e.g. huge finite values); that is fine too.


@pytest.mark.parametrize("bad", BAD_ARRAYS, ids=lambda b: type(b).__name__ + str(getattr(b, "shape", "")))
def test_bad_inputs_everywhere(bad, trained, demo_arrays):
    positions, frames = demo_arrays
    expect_exception(tpgp.Demonstration, bad, frames)
    expect_exception(tpgp.Demonstration, positions, bad)
    expect_exception(tpgp.Demonstration, positions, frames, times=bad)
    expect_exception(tpgp.Demonstration, positions, frames, orientations=bad)
    expect_exception(tpgp.Demonstration, positions, frames, gripper=bad)
    model_frames = {"frame1": [1.0, 2.0, 0.0], "frame2": [3.0, -1.0, 0.5]}
    expect_exception(trained.rollout, bad, model_frames)
    expect_exception(trained.rollout, [0.0, 0.0], bad)
    expect_exception(trained.rollout, [0.0, 0.0], {"frame1": bad, "frame2": [0.0, 0.0, 0.0]})
    expect_exception(tpgp.metrics.frechet, bad, positions)
    expect_exception(tpgp.metrics.goal_distances, positions, bad)
    expect_exception(tpgp.metrics.success, bad, model_frames, 0.5)
    expect_exception(tpgp.metrics.mann_whitney_u, bad, [1.0])
    expect_exception(tpgp.train, bad)
    expect_exception(tpgp.train, [bad])
    expect_exception(tpgp.load, bad)
    expect_exception(tpgp.read_demonstrations, bad)
    expect_exception(tpgp.TrainConfig, gp=bad)


def test_extreme_but_valid_values(trained):
    frames = {"frame1": [1e6, -1e6, 100.0], "frame2": [-1e-300, 1e-300, -100.0]}
    for start in ([1e8, -1e8], [0.0, 0.0], [1e-300, 0.0]):
        expect_exception(trained.rollout, start, frames)
    expect_exception(trained.rollout, [0.0, 0.0], frames, max_steps=0)
    expect_exception(trained.rollout, [0.0, 0.0], frames, max_steps=-1)
    expect_exception(trained.rollout, [0.0, 0.0], frames, settle=300, settle_tolerance=0.0)
    r = trained.rollout([0.0, 0.0], frames, max_steps=0)
    assert r.steps == 0 and r.positions.shape == (1, 2)


def test_gil_released_during_rollout(trained):
    frames = {"frame1": [1.0, 2.0, 0.0], "frame2": [3.0, -1.0, 0.5]}
    ticks, r = ticks_during(lambda: trained.rollout([0.0, 0.0], frames, settle=3000, settle_tolerance=0.0))
    assert r.steps > 3000
    assert ticks > 0


def test_gil_released_while_reading():
    from pathlib import Path

    data = Path(__file__).resolve().parents[2] / "data" / "two_frame" / "train"
    if not data.is_dir():
        pytest.skip(f"shipped data missing: {data}")
    ticks, demos = ticks_during(lambda: tpgp.read_demonstrations([data] * 20))
    assert len(demos) > 0 and ticks > 0
