"""`tpgp.train(..., method="tpgmm")`: the TP-GMM baseline behind the same API as TPGP models.

It reaches the goals of held-out configurations, saves and loads (``tpgp.load`` tells the two
file formats apart), pickles, rolls out the same as ``tpgp rollout`` on a CLI-trained file,
and fails with the package's exceptions on bad input.
"""

from __future__ import annotations

import copy
import json
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_cli_parity import CLI, DATA

import tpgp


@pytest.fixture(scope="module")
def task():
    return tpgp.synth("two_frame", n_train=10, n_test=10, seed=5)


@pytest.fixture(scope="module")
def gmm(task):
    return tpgp.train(task.train, method="tpgmm")


def test_train_returns_a_tpgmm_model(gmm, task):
    assert isinstance(gmm, tpgp.TpGmmModel)
    assert gmm.method == "tpgmm" and tpgp.train(task.train[:3], config={"phi_grid": 30, "gp": {"inducing": 10, "max_iter": 5}}).method == "tpgp"
    assert (gmm.dim, gmm.frame_names, gmm.components, gmm.reproduction) == (2, ["frame1", "frame2"], 12, "lqr")
    # The default number of points is the demonstrations' mean length.
    assert gmm.points == round(np.mean([len(d) for d in task.train]))
    info = gmm.fit_info
    # One value at the initial M-step, then one per EM iteration.
    assert len(info["log_likelihood"]) == info["iterations"] + 1 >= 2
    assert "TpGmmModel(dim=2" in repr(gmm)


def test_rollout_reaches_held_out_goals(gmm, task):
    reached = 0
    for d in task.test:
        r = gmm.rollout(d.positions[0], d.frames)
        assert isinstance(r, tpgp.Rollout)
        n = gmm.points
        assert r.positions.shape == (n, 2) and len(r) == n and r.steps == n - 1
        np.testing.assert_array_equal(r.positions[0], d.positions[0])  # the LQR starts at the start
        np.testing.assert_allclose(r.phi, np.arange(n) / (n - 1), rtol=0, atol=1e-15)
        assert r.alpha.shape == (n, 0) and r.variance.shape == (n, 0)
        assert r.gripper is None and r.orientations is None
        reached += tpgp.metrics.success(r.positions, task.world_goals(d.frames), task.tolerance)
    # What the baseline is offered for (measured: 10 of 10 for this seed).
    assert reached >= 9, f"{reached}/10 held-out configurations reached"


def test_frames_as_array_or_dict_give_the_same(gmm, task):
    d = task.test[0]
    by_name = gmm.rollout(d.positions[0], d.frames).positions
    by_order = gmm.rollout(d.positions[0], d.frame_poses).positions
    np.testing.assert_array_equal(by_name, by_order)
    swapped = {"frame2": d.frames["frame2"], "frame1": d.frames["frame1"]}
    np.testing.assert_array_equal(gmm.rollout(d.positions[0], swapped).positions, by_name)


def test_save_load_json_pickle(gmm, task, tmp_path):
    d = task.test[1]
    ref = gmm.rollout(d.positions[0], d.frames).positions
    path = tmp_path / "g.json"
    gmm.save(path)
    assert json.loads(path.read_text())["format"] == "tpgp-tpgmm"
    assert path.read_text() == gmm.to_json()
    loaded = tpgp.load(path)
    assert isinstance(loaded, tpgp.TpGmmModel)
    copies = [loaded, tpgp.TpGmmModel.load(str(path)), tpgp.TpGmmModel.from_json(gmm.to_json()), pickle.loads(pickle.dumps(gmm)), copy.deepcopy(gmm)]
    for m in copies:
        np.testing.assert_array_equal(m.rollout(d.positions[0], d.frames).positions, ref)
    # tpgp.load still returns TPGP models for TPGP files.
    tpgp_model = tpgp.train(task.train[:3], config={"phi_grid": 30, "gp": {"inducing": 10, "max_iter": 5}})
    tpgp_model.save(tmp_path / "m.json")
    assert isinstance(tpgp.load(tmp_path / "m.json"), tpgp.Model)


def test_tpgp_only_uses_raise(gmm, tmp_path):
    with pytest.raises(tpgp.TpgpError, match="no per-step policy"):
        gmm.policy()
    with pytest.raises(TypeError):
        gmm.rollout([0.0, 0.0], [[0, 0, 0], [1, 1, 0]], max_steps=10)  # type: ignore[call-arg]
    gmm.save(tmp_path / "g.json")
    with pytest.raises(tpgp.TpgpError, match="format is 'tpgp-tpgmm', expected 'tpgp-model'"):
        tpgp.Model.load(tmp_path / "g.json")


def test_bad_files_raise_the_package_errors(gmm, tmp_path):
    doc = json.loads(gmm.to_json())
    doc["version"] = 2
    newer = tmp_path / "newer.json"
    newer.write_text(json.dumps(doc))
    with pytest.raises(tpgp.TpgpError, match=r"newer.json: TP-GMM model file format version 2, this tpgp reads version 1"):
        tpgp.load(newer)
    doc = json.loads(gmm.to_json())
    doc["model"]["gmm"]["priors"][0] = -0.5
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    for load in (tpgp.load, tpgp.TpGmmModel.load):
        with pytest.raises(tpgp.TpgpError, match="bad.json: invalid TP-GMM model: priors"):
            load(bad)
    cut = tmp_path / "cut.json"
    cut.write_text(gmm.to_json()[:500])
    with pytest.raises(tpgp.TpgpError, match="cut.json"):
        tpgp.load(cut)
    with pytest.raises(tpgp.TpgpError, match="<model text>"):
        tpgp.TpGmmModel.from_json(gmm.to_json()[:500])
    with pytest.raises(tpgp.TpgpFileNotFoundError):
        tpgp.load(tmp_path / "missing.json")
    with pytest.raises(tpgp.TpgpIOError):
        tpgp.TpGmmModel.load(tmp_path)  # a directory
    with pytest.raises(tpgp.TpgpIOError):
        gmm.save(tmp_path / "no" / "such" / "dir.json")


def test_bad_arguments(gmm, task):
    with pytest.raises(ValueError, match="method: expected 'tpgp' or 'tpgmm', got 'gmm'"):
        tpgp.train(task.train, method="gmm")  # type: ignore[call-overload]
    with pytest.raises(TypeError, match="unknown field 'gp'"):
        tpgp.train(task.train, config={"gp": {"inducing": 10}}, method="tpgmm")
    with pytest.raises(TypeError, match="with method=\"tpgmm\" expected a dict"):
        tpgp.train(task.train, config=tpgp.TrainConfig(), method="tpgmm")  # type: ignore[call-overload]
    with pytest.raises(tpgp.TpgpError, match="components = 0 is invalid"):
        tpgp.train(task.train, config={"components": 0}, method="tpgmm")
    with pytest.raises(tpgp.TpgpError, match="reproduction must be 'lqr' or 'gmr'"):
        tpgp.train(task.train, config={"reproduction": "spline"}, method="tpgmm")
    with pytest.raises(tpgp.TpgpError, match="demonstrations"):
        tpgp.train(task.train[:1], method="tpgmm")
    d = task.test[0]
    with pytest.raises(ValueError, match="frames"):
        gmm.rollout(d.positions[0], {"frame1": d.frames["frame1"]})
    with pytest.raises(ValueError, match="start"):
        gmm.rollout([0.0, float("nan")], d.frames)


def test_config_fields_and_gmr(task):
    g = tpgp.train(task.train, config={"components": 6, "steps": 40, "reproduction": "gmr", "seed": 3, "init": "k_means"}, method="tpgmm", seed=9)
    assert (g.components, g.points, g.reproduction) == (6, 40, "gmr")
    d = task.test[0]
    assert g.rollout(d.positions[0], d.frames).positions.shape == (40, 2)


@pytest.mark.skipif(CLI is None, reason="the tpgp CLI is not built (cargo build -p tpgp-cli, or set TPGP_BIN)")
def test_cli_trained_tpgmm_rolls_out_the_same_in_python(tmp_path):
    path = tmp_path / "cli.tpgmm.json"
    subprocess.run([CLI, "--quiet", "train", "--method", "tpgmm", str(DATA / "train"), "-o", str(path)], check=True, capture_output=True)
    model = tpgp.load(path)
    assert isinstance(model, tpgp.TpGmmModel)
    # The same fit in Python from the same recordings.
    mine = tpgp.train(tpgp.read_demonstrations(DATA / "train"), method="tpgmm")
    demo_path = sorted((DATA / "test").glob("*.mcap"))[0]
    out = tmp_path / "r.json"
    subprocess.run([CLI, "--quiet", "rollout", str(path), "--frames-from", str(demo_path), "-o", str(out)], check=True, capture_output=True)
    doc = json.loads(out.read_text())
    assert doc["method"] == "tpgmm" and doc["alpha"] is None and doc["variance"] is None
    d = tpgp.read_demonstrations(demo_path)[0]
    for m in (model, mine):
        r = m.rollout(d.positions[0], d.frames)
        np.testing.assert_allclose(np.array(doc["positions"]), r.positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(doc["phi"]), r.phi, rtol=0, atol=1e-12)
    # And a Python-trained file in the CLI.
    mine.save(tmp_path / "py.json")
    proc = subprocess.run([CLI, "--quiet", "eval", str(tmp_path / "py.json"), str(demo_path), "--json"], check=True, capture_output=True, text=True)
    assert json.loads(proc.stdout)["method"] == "tpgmm"
    assert Path(tmp_path / "py.json").is_file()
