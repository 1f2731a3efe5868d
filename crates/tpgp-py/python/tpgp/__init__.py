"""tpgp: Task-Parameterised Gaussian Processes.

Learn a skill that involves several task frames (approach the object, then the shelf) from a
handful of demonstrations, and run it for frame configurations never seen in training. The
algorithms live in the Rust crate ``tpgp-core``; this package is a thin numpy adapter over it,
and reads and writes the same model files as the ``tpgp`` command-line tool.

Arrays go in as anything numpy can read (float64 of any memory layout is used as is, integer
and float32 data are converted) and come out as fresh float64 arrays. Poses are ``[x, y, yaw]``
in 2D and ``[x, y, z, qx, qy, qz, qw]`` in 3D. Frames are given as a dict ``name -> pose`` or
as one pose per frame in the model's ``frame_names`` order.

Example
-------
>>> import tpgp
>>> tasks = tpgp.synth("two_frame", n_train=10, n_test=5, seed=1)
>>> model = tpgp.train(tasks.train, seed=0)                       # doctest: +SKIP
>>> test = tasks.test[0]
>>> r = model.rollout(test.positions[0], test.frames)              # doctest: +SKIP
>>> tpgp.metrics.success(r.positions, tasks.world_goals(test.frames), tasks.tolerance)  # doctest: +SKIP
True

Where the TP-GMM baseline reaches goals more reliably, ``tpgp.train(tasks.train,
method="tpgmm")`` returns a :class:`TpGmmModel` with the same ``rollout``, ``save`` and
``tpgp.load``; it plans whole trajectories, so it has no per-step policy or relevance weights.
"""

from __future__ import annotations

from . import metrics
from ._errors import TpgpError, TpgpFileNotFoundError, TpgpIOError
from ._tpgp import Demonstration, Model, Policy, Rollout, Step, TaskSet, TpGmmModel, TrainConfig, __version__, load, read_demonstrations, read_scene, suggest, synth, train

__all__ = [
    "Demonstration",
    "Model",
    "Policy",
    "Rollout",
    "Step",
    "TaskSet",
    "TpGmmModel",
    "TpgpError",
    "TpgpFileNotFoundError",
    "TpgpIOError",
    "TrainConfig",
    "__version__",
    "load",
    "metrics",
    "read_demonstrations",
    "read_scene",
    "suggest",
    "synth",
    "train",
]
