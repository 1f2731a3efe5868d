"""tpgp.suggest: configurations inside the bounds, ranked, usable by rollout; errors."""

from __future__ import annotations

import numpy as np
import pytest

import tpgp


def demonstrated_range(tasks, name):
    origins = np.array([d.frames[name][:2] for d in tasks.train])
    return origins.min(axis=0), origins.max(axis=0)


def test_suggestions_lie_in_the_demonstrated_range_and_are_ranked(trained, two_frame_set):
    found = tpgp.suggest(trained, n=3, candidates=32, seed=1)
    assert [s["rank"] for s in found] == [1, 2, 3]
    totals = [s["score"]["total"] for s in found]
    assert totals == sorted(totals, reverse=True)
    for s in found:
        for name, pose in s["frames"].items():
            lo, hi = demonstrated_range(two_frame_set, name)
            assert np.all(pose[:2] >= lo - 1e-9) and np.all(pose[:2] <= hi + 1e-9), (name, pose)
        # What a suggestion gives is what rollout takes.
        r = trained.rollout(s["start"], s["frames"])
        assert len(r.positions) > 1
    assert tpgp.suggest(trained, n=3, candidates=32, seed=1)[0]["frames"]["frame1"].tolist() == (
        found[0]["frames"]["frame1"].tolist()
    )


def test_a_box_and_around(trained, two_frame_set):
    found = tpgp.suggest(trained, n=2, candidates=16, box={"frame1": [2, 4, -1, 1, 0, 0.5]})
    for s in found:
        x, y, yaw = s["frames"]["frame1"]
        assert 2 <= x <= 4 and -1 <= y <= 1 and -1e-9 <= yaw <= 0.5 + 1e-9
    # A training demonstration: inside the demonstrated range, so the neighbourhood is not cut.
    demo = two_frame_set.train[1]
    near = tpgp.suggest(trained, n=1, candidates=16, around=demo, radius=0.05)
    assert np.allclose(near[0]["start"], demo.positions[0])
    lo, hi = demonstrated_range(two_frame_set, "frame2")
    offset = np.abs(near[0]["frames"]["frame2"][:2] - demo.frames["frame2"][:2])
    assert np.all(offset <= 0.05 * (hi - lo) + 1e-9), offset


def test_a_poorly_covered_configuration_scores_higher(trained, two_frame_set):
    top = tpgp.suggest(trained, n=1, candidates=32)[0]["score"]["total"]
    d = two_frame_set.train[0]
    shown = tpgp.suggest(trained, n=1, candidates=1, around=d, radius=0.0)[0]["score"]["total"]
    assert top > shown


def test_errors_name_the_argument(trained):
    with pytest.raises(tpgp.TpgpError, match="n is 0"):
        tpgp.suggest(trained, n=0)
    with pytest.raises(ValueError, match="box: the model has no frame 'nosuch'"):
        tpgp.suggest(trained, box={"nosuch": [0, 1, 0, 1]})
    with pytest.raises(ValueError, match=r"box\['frame1'\].*3 values"):
        tpgp.suggest(trained, box={"frame1": [0, 1, 0]})
    with pytest.raises(ValueError, match=r"box\['frame1'\].*x range"):
        tpgp.suggest(trained, box={"frame1": [1, 0, 0, 1]})
