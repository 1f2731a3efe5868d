"""train / save / load / rollout: shapes, round trips, determinism and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import FAST_CONFIG, ticks_during

import tpgp


def test_model_properties(trained, two_frame_set):
    assert trained.dim == 2
    assert trained.frame_names == ["frame1", "frame2"]
    assert trained.train_points > 0 and trained.max_steps > 0
    report = trained.train_report
    assert report["demos"] == len(two_frame_set.train)
    assert report["unvisited_frames"] == []
    assert [name for name, _ in report["stages"]][0] == "alignment"
    assert "Model(dim=2" in repr(trained)


def test_rollout_shapes_and_dtypes(trained, two_frame_set):
    d = two_frame_set.test[0]
    r = trained.rollout(d.positions[0], d.frames)
    rows = len(r)
    assert rows == r.steps + 1 and rows > 10
    assert r.positions.shape == (rows, 2)
    assert r.phi.shape == (rows,)
    assert r.alpha.shape == (rows, 2) and r.variance.shape == (rows, 2)
    for a in (r.positions, r.phi, r.alpha, r.variance):
        assert a.dtype == np.float64 and a.flags.c_contiguous
    np.testing.assert_allclose(r.alpha.sum(axis=1), 1.0, atol=1e-12)
    assert (r.variance >= 0).all()
    np.testing.assert_array_equal(r.positions[0], d.positions[0])
    # phi never decreases (it may wait at a goal: the phase gate) and runs to the end.
    assert r.phi[0] == 0.0 and np.all(np.diff(r.phi) >= 0) and r.phi[-1] == 1.0
    assert r.gripper is None and r.orientations is None
    assert r.frame_names == trained.frame_names


def test_rollout_frame_forms_agree(trained, two_frame_set):
    d = two_frame_set.test[1]
    start = d.positions[0]
    ref = trained.rollout(start, d.frames)
    poses = d.frame_poses
    reordered = {"frame2": poses[1], "frame1": poses[0]}
    for frames in (poses, np.asfortranarray(poses), poses.tolist(), reordered):
        r = trained.rollout(start.tolist(), frames)
        np.testing.assert_array_equal(r.positions, ref.positions)
    # float32 input is converted (so equal to the float64 of the rounded values).
    r32 = trained.rollout(start.astype(np.float32), poses.astype(np.float32))
    r64 = trained.rollout(start.astype(np.float32).astype(float), poses.astype(np.float32).astype(float))
    np.testing.assert_array_equal(r32.positions, r64.positions)


def test_rollout_caps_and_settle(trained, two_frame_set):
    d = two_frame_set.test[0]
    r = trained.rollout(d.positions[0], d.frames, max_steps=5)
    assert r.steps == 5
    plain = trained.rollout(d.positions[0], d.frames)
    settled = trained.rollout(d.positions[0], d.frames, settle=50, settle_tolerance=1e-9)
    assert settled.steps >= plain.steps
    np.testing.assert_array_equal(settled.positions[: plain.steps], plain.positions[: plain.steps])
    with pytest.raises(ValueError, match="settle_tolerance: expected a finite length"):
        trained.rollout(d.positions[0], d.frames, settle=5, settle_tolerance=-1.0)


def test_save_load_round_trip(trained, two_frame_set, tmp_path):
    path = tmp_path / "model.json"
    trained.save(path)
    loaded = tpgp.load(path)
    assert loaded.frame_names == trained.frame_names and loaded.dim == 2
    assert loaded.train_report is None
    again = tpgp.Model.load(str(path))
    d = two_frame_set.test[2]
    a = trained.rollout(d.positions[0], d.frames)
    for m in (loaded, again):
        b = m.rollout(d.positions[0], d.frames)
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.alpha, b.alpha)
    # Saving the loaded model gives the same bytes (every f64 round-trips).
    path2 = tmp_path / "again.json"
    loaded.save(path2)
    assert path.read_bytes() == path2.read_bytes()


def test_training_is_deterministic(two_frame_set, trained, tmp_path):
    again = tpgp.train(two_frame_set.train, config=tpgp.TrainConfig(**FAST_CONFIG), seed=0)
    trained.save(tmp_path / "a.json")
    again.save(tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()


def test_train_config():
    c = tpgp.TrainConfig(phi_grid=60, gp={"inducing": 15})
    assert c.phi_grid == 60 and c.gp["inducing"] == 15
    assert c.gp["max_iter"] == tpgp.TrainConfig().gp["max_iter"]  # nested fields merge
    d = c.replace(seed=3)
    assert d.seed == 3 and d.phi_grid == 60 and c.seed == 0
    assert c == tpgp.TrainConfig(**c.to_dict()) and c != d
    assert tpgp.TrainConfig(split={"disjoint": {"classifier_share": 0.3}}).split == {
        "disjoint": {"classifier_share": 0.3}
    }
    with pytest.raises(TypeError, match=r"config: unknown field 'phi_gird'; the fields are \["):
        tpgp.TrainConfig(phi_gird=3)
    with pytest.raises(TypeError, match=r"unknown field 'gp.inducing_points'"):
        tpgp.TrainConfig(gp={"inducing_points": 3})
    with pytest.raises(tpgp.TpgpError, match="config: invalid type"):
        tpgp.TrainConfig(phi_grid="many")
    with pytest.raises(AttributeError, match="no field 'nope'"):
        tpgp.TrainConfig().nope


def test_train_errors(two_frame_set):
    demos = two_frame_set.train
    with pytest.raises(tpgp.TpgpError, match="no demonstrations given"):
        tpgp.train([])
    with pytest.raises(TypeError, match=r"demos\[1\]: expected a tpgp.Demonstration, got dict"):
        tpgp.train([demos[0], {}])
    with pytest.raises(TypeError, match="demos: expected a sequence"):
        tpgp.train(3)
    with pytest.raises(TypeError, match="config: expected a tpgp.TrainConfig or a dict"):
        tpgp.train(demos, config=[1, 2])
    with pytest.raises(tpgp.TpgpError, match="phi_grid must be at least 10"):
        tpgp.train(demos, config={"phi_grid": 3})
    # Frames are matched by name; a demonstration with other names is refused.
    other = tpgp.Demonstration(demos[1].positions, dict(zip(["a", "b"], demos[1].frame_poses)), times=demos[1].times)
    with pytest.raises(ValueError, match=r"demos\[1\]: unknown frame name 'a'; the frames are \['frame1', 'frame2'\]"):
        tpgp.train([demos[0], other])


def test_train_matches_frames_by_name(two_frame_set):
    """Frames dicts listing the frames in another order train the same model."""

    def rebuilt(order):
        return [tpgp.Demonstration(d.positions, {k: d.frames[k] for k in order}, times=d.times) for d in two_frame_set.train]

    straight = rebuilt(["frame1", "frame2"])
    swapped = rebuilt(["frame2", "frame1"])
    a = tpgp.train(straight[:1] + swapped[1:], config=FAST_CONFIG)
    b = tpgp.train(straight, config=FAST_CONFIG)
    assert a.frame_names == b.frame_names == ["frame1", "frame2"]
    d = two_frame_set.test[0]
    np.testing.assert_array_equal(a.rollout(d.positions[0], d.frames).positions, b.rollout(d.positions[0], d.frames).positions)


def test_rollout_argument_errors(trained):
    frames = {"frame1": [1.0, 2.0, 0.0], "frame2": [3.0, -1.0, 0.5]}
    with pytest.raises(ValueError, match=r"start: expected a \(2,\) float array, got shape \(3,\)"):
        trained.rollout([0.0, 0.0, 0.0], frames)
    with pytest.raises(TypeError, match=r"start: expected a \(2,\) float array, got an array of dtype complex128"):
        trained.rollout(np.zeros(2, dtype=complex), frames)
    with pytest.raises(ValueError, match=r"frames: unknown frame name 'shelf'; the frames are \['frame1', 'frame2'\]"):
        trained.rollout([0.0, 0.0], {**frames, "shelf": [0.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match=r"frames: missing frame 'frame2'"):
        trained.rollout([0.0, 0.0], {"frame1": frames["frame1"]})
    with pytest.raises(ValueError, match=r"frames: expected a \(2, 3\) array: one pose per frame"):
        trained.rollout([0.0, 0.0], [frames["frame1"]])
    with pytest.raises(ValueError, match=r"frames\['frame1'\]: expected a 2D pose"):
        trained.rollout([0.0, 0.0], {"frame1": [0.0] * 7, "frame2": frames["frame2"]})
    with pytest.raises(tpgp.TpgpError, match="expected a finite number"):
        trained.rollout([np.nan, 0.0], frames)


def test_load_errors(tmp_path, trained):
    missing = tmp_path / "nope.json"
    with pytest.raises(tpgp.TpgpFileNotFoundError, match="nope.json") as info:
        tpgp.load(missing)
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, tpgp.TpgpError)
    with pytest.raises(tpgp.TpgpIOError):
        tpgp.load(tmp_path)  # a directory
    good = tmp_path / "good.json"
    trained.save(good)
    text = good.read_text()
    doc = json.loads(text)
    newer = dict(doc, version=doc["version"] + 1)
    inconsistent = json.loads(text)
    inconsistent["model"]["frame_names"].append("extra")
    cases = {
        "garbage.json": "this is not json",
        "empty.json": "",
        "truncated.json": text[: len(text) // 2],
        "wrong_kind.json": json.dumps(dict(doc, format="something-else")),
        "newer.json": json.dumps(newer),
        "inconsistent.json": json.dumps(inconsistent),
        "no_model.json": json.dumps({"format": doc["format"], "version": doc["version"]}),
    }
    for name, content in cases.items():
        p = tmp_path / name
        p.write_text(content)
        with pytest.raises(tpgp.TpgpError, match=name) as info:
            tpgp.load(p)
        assert not isinstance(info.value, OSError), (name, info.value)
    with pytest.raises(tpgp.TpgpIOError, match="no_such_dir"):
        trained.save(tmp_path / "no_such_dir" / "m.json")


def test_gil_released_during_training(two_frame_set):
    """Another Python thread keeps running while the core trains."""
    # Long enough (~0.5 s) that the other thread gets scheduled even on a loaded machine.
    config = dict(FAST_CONFIG, gp={"inducing": 40, "max_iter": 100})
    ticks, model = ticks_during(lambda: tpgp.train(two_frame_set.train, config=config))
    assert isinstance(model, tpgp.Model)
    assert ticks > 0


def test_json_and_pickle(trained, two_frame_set, tmp_path):
    import copy
    import pickle

    text = trained.to_json()
    trained.save(tmp_path / "m.json")
    assert (tmp_path / "m.json").read_text() == text
    d = two_frame_set.test[0]
    ref = trained.rollout(d.positions[0], d.frames).positions
    for m in (tpgp.Model.from_json(text), pickle.loads(pickle.dumps(trained)), copy.deepcopy(trained)):
        np.testing.assert_array_equal(m.rollout(d.positions[0], d.frames).positions, ref)
    with pytest.raises(tpgp.TpgpError, match="not a valid tpgp model file"):
        tpgp.Model.from_json("{")


def test_save_never_replaces_a_fifo_and_keeps_permissions(trained, tmp_path):
    """Saving goes through the file layer: a FIFO is refused, a link is written through, and a
    replaced file keeps its mode (issue 20)."""
    import os
    import stat

    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(tpgp.TpgpError, match="is a FIFO, not a regular file"):
        trained.save(fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    real = tmp_path / "real.json"
    real.write_text("old")
    os.chmod(real, 0o600)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    trained.save(link)
    assert link.is_symlink() and real.read_text() == trained.to_json()
    assert stat.S_IMODE(os.stat(real).st_mode) == 0o600


def test_add_demonstrations(two_frame_set, tmp_path):
    first = tpgp.train(two_frame_set.train[:4], config=FAST_CONFIG, seed=0)
    # Through the file: the model keeps what it was trained on.
    first.save(tmp_path / "first.json")
    loaded = tpgp.load(tmp_path / "first.json")
    grown = loaded.add(two_frame_set.train[4:])
    assert grown.train_report["demos"] == 5
    assert grown.train_points == first.train_points * 5 // 4
    assert first.train_points == loaded.train_points  # the old model is unchanged
    # The recorded configuration is the one training used; giving it explicitly is the same.
    again = first.add(two_frame_set.train[4:], config=FAST_CONFIG)
    assert again.to_json() == grown.to_json()
    fewer = first.add(two_frame_set.train[4:], warm_iter=1)
    assert fewer.to_json() != grown.to_json()
    demo = two_frame_set.test[0]
    out = grown.rollout(demo.positions[0], demo.frames)
    assert np.isfinite(out.positions).all() and out.phi[-1] >= 1.0
    with pytest.raises(tpgp.TpgpError, match="at least 1 warm-start iteration"):
        first.add(two_frame_set.train[4:], warm_iter=0)


def test_select_chooses_the_configuration_by_validation(two_frame_set):
    demos = two_frame_set.train
    chosen = tpgp.train(demos, config=FAST_CONFIG, seed=0, select=True)
    validation = chosen.provenance["validation"]
    # Every variant of `tpgp train`'s search, each demonstration held out once in 3 folds.
    assert [row["variant"] for row in validation["table"]] == [
        "as_configured",
        "disjoint",
        "no_additions",
        "disjoint_no_additions",
    ]
    assert (validation["folds"], validation["demos"]) == (3, len(demos))
    assert all(0.0 <= row["own_success"] <= 1.0 for row in validation["table"])
    stored = json.loads(chosen.to_json())["model"]["gains"]
    assert {k: stored[k] for k in ("p_v", "p_phi", "k_corr")} == {
        k: validation["gains"][k] for k in ("p_v", "p_phi", "k_corr")
    }
    # The recorded configuration is the winner's: it trains the same model without a search.
    config = chosen.provenance["config"]
    assert config.get("tune") is None
    again = tpgp.train(demos, config=config, seed=0)
    assert again.provenance.get("validation") is None
    demo = two_frame_set.test[0]
    a = chosen.rollout(demo.positions[0], demo.frames).positions
    b = again.rollout(demo.positions[0], demo.frames).positions
    assert np.array_equal(a, b)
    # Without select, no search.
    assert tpgp.train(demos, config=FAST_CONFIG, seed=0).provenance.get("validation") is None
    with pytest.raises(tpgp.TpgpError, match="3"):
        tpgp.train(demos[:2], config=FAST_CONFIG, select=True)
    with pytest.raises(ValueError, match="select"):
        tpgp.train(demos, method="tpgmm", select=True)
