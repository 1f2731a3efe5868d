"""The CLI and the wheel share models: a model trained by `tpgp train` rolls out the same in
Python as in `tpgp rollout` (to 1e-12), and a model trained in Python the same in the CLI.

Needs the `tpgp` binary: $TPGP_BIN, or target/{debug,release}/tpgp of this checkout
(scripts/test-python.sh builds it). Skipped with a reason otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import FAST_CONFIG

import tpgp

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data" / "two_frame"
TOL = 1e-12


def find_cli():
    candidates = [os.environ.get("TPGP_BIN"), ROOT / "target" / "debug" / "tpgp", ROOT / "target" / "release" / "tpgp", shutil.which("tpgp")]
    for c in candidates:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return str(c)
    return None


CLI = find_cli()
pytestmark = [
    pytest.mark.skipif(CLI is None, reason="the tpgp CLI is not built (cargo build -p tpgp-cli, or set TPGP_BIN)"),
    pytest.mark.skipif(not (DATA / "train").is_dir(), reason=f"shipped data missing: {DATA}"),
]


def cli(*args):
    proc = subprocess.run([CLI, "--quiet", *map(str, args)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"tpgp {' '.join(map(str, args))} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def cli_rollout(model_path, out, *extra):
    cli("rollout", model_path, "-o", out, *extra)
    return json.loads(Path(out).read_text())


def assert_same(doc, r, dim=2):
    assert doc["steps"] == r.steps
    np.testing.assert_allclose(np.array(doc["positions"]), r.positions, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.array(doc["phi"]), r.phi, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.array(doc["alpha"]), r.alpha, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.array(doc["variance"]), r.variance, rtol=0, atol=TOL)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("parity")
    (d / "config.json").write_text(json.dumps(tpgp.TrainConfig(**FAST_CONFIG).to_dict()))
    return d


@pytest.fixture(scope="module")
def cli_model(workdir):
    path = workdir / "cli.model.json"
    cli("train", DATA / "train", "-o", path, "--config", workdir / "config.json", "--seed", 4)
    return path


@pytest.fixture(scope="module")
def test_demos():
    return sorted((DATA / "test").glob("*.mcap"))[:3]


def test_cli_model_in_python(cli_model, workdir, test_demos):
    model = tpgp.load(cli_model)
    for i, demo_path in enumerate(test_demos):
        doc = cli_rollout(cli_model, workdir / f"cli_{i}.json", "--frames-from", demo_path)
        d = tpgp.read_demonstrations(demo_path)[0]
        assert_same(doc, model.rollout(d.positions[0], d.frames))


def test_cli_frames_and_settle(cli_model, workdir):
    """Frames and start given on the command line (exact decimal repr), with a settle phase."""
    model = tpgp.load(cli_model)
    frames = {"frame1": [3.25, -4.5, 0.75], "frame2": [-2.0, 6.125, -1.5]}
    start = [0.5, -0.25]
    args = [f"--frame={name}={','.join(repr(v) for v in pose)}" for name, pose in frames.items()]
    doc = cli_rollout(cli_model, workdir / "cli_frames.json", *args, f"--start={start[0]!r},{start[1]!r}", "--settle", 40, "--settle-tolerance", 1e-4, "--max-steps", 150)
    assert_same(doc, model.rollout(start, frames, max_steps=150, settle=40, settle_tolerance=1e-4))


def test_python_model_in_cli(workdir, test_demos):
    demos = tpgp.read_demonstrations(DATA / "train")
    model = tpgp.train(demos, config=FAST_CONFIG, seed=4)
    path = workdir / "py.model.json"
    model.save(path)
    for i, demo_path in enumerate(test_demos):
        doc = cli_rollout(path, workdir / f"py_{i}.json", "--frames-from", demo_path)
        d = tpgp.read_demonstrations(demo_path)[0]
        assert_same(doc, model.rollout(d.positions[0], d.frames))


def test_same_training_same_file(cli_model, workdir):
    """Python and the CLI train the identical model from the same files, config and seed."""
    model = tpgp.train(tpgp.read_demonstrations(DATA / "train"), config=FAST_CONFIG, seed=4)
    path = workdir / "py_same.model.json"
    model.save(path)
    py_doc, cli_doc = json.loads(path.read_text()), json.loads(Path(cli_model).read_text())
    # Provenance says how each was made: the same configuration, files only for the CLI.
    py_prov, cli_prov = py_doc["model"].pop("provenance"), cli_doc["model"].pop("provenance")
    assert py_doc == cli_doc
    assert py_prov["config"] == cli_prov["config"] and py_prov["config"]["seed"] == 4
    assert py_prov["sources"] == [] and len(cli_prov["sources"]) == len(sorted((DATA / "train").glob("*.mcap")))
