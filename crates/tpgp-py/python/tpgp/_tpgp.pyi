"""Type stubs of the native module ``tpgp._tpgp`` (re-exported by ``tpgp``)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any, Literal, NoReturn, TypeAlias, final, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "__version__",
    "_bench_rollout",
    "_bench_step",
    "_model_from_json",
    "_tpgmm_from_json",
    "Demonstration",
    "Model",
    "Policy",
    "Rollout",
    "Step",
    "TaskSet",
    "TpGmmModel",
    "TrainConfig",
    "frechet",
    "goal_distances",
    "load",
    "mann_whitney_u",
    "read_demonstrations",
    "read_scene",
    "success",
    "suggest",
    "synth",
    "train",
]

__version__: str

_FloatArray: TypeAlias = NDArray[np.float64]
_PathLike: TypeAlias = str | os.PathLike[str]
#: Task-frame poses: ``{name: pose}`` or one pose per frame in order, where a pose is
#: ``[x, y, yaw]`` (2D) or ``[x, y, z, qx, qy, qz, qw]`` (3D).
_Frames: TypeAlias = Mapping[str, ArrayLike] | ArrayLike

@final
class Demonstration:
    """One demonstration: positions over time and the pose of every task frame."""

    def __new__(
        cls,
        positions: ArrayLike,
        frames: _Frames,
        times: ArrayLike | None = None,
        orientations: ArrayLike | None = None,
        gripper: ArrayLike | None = None,
        frame_names: Sequence[str] | None = None,
    ) -> Demonstration: ...
    @property
    def dim(self) -> int: ...
    @property
    def positions(self) -> _FloatArray: ...
    @property
    def times(self) -> _FloatArray: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def frame_poses(self) -> _FloatArray: ...
    @property
    def frames(self) -> dict[str, _FloatArray]: ...
    @property
    def orientations(self) -> _FloatArray | None: ...
    @property
    def gripper(self) -> _FloatArray | None: ...
    @property
    def path_length(self) -> float: ...
    def __len__(self) -> int: ...

@final
class TrainConfig:
    """Training settings; ``TrainConfig(**fields)`` overrides defaults."""

    def __new__(cls, **fields: Any) -> TrainConfig: ...
    def replace(self, **fields: Any) -> TrainConfig: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __getattr__(self, name: str) -> Any: ...

@final
class Model:
    """A trained TPGP model (same file format as the ``tpgp`` CLI)."""

    @staticmethod
    def load(path: _PathLike) -> Model: ...
    def save(self, path: _PathLike) -> None: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> Model: ...
    def __reduce__(self) -> tuple[Any, tuple[str]]: ...
    @property
    def method(self) -> Literal["tpgp"]: ...
    @property
    def dim(self) -> int: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def train_points(self) -> int: ...
    @property
    def train_report(self) -> dict[str, Any] | None: ...
    def rollout(
        self,
        start: ArrayLike,
        frames: _Frames,
        max_steps: int | None = None,
        settle: int | None = None,
        settle_tolerance: float = 1e-3,
        rate: float | None = None,
    ) -> Rollout: ...
    def rollout_batch(
        self,
        starts: ArrayLike,
        frames: Any,
        max_steps: int | None = None,
        settle: int | None = None,
        settle_tolerance: float = 1e-3,
        rate: float | None = None,
    ) -> list[Rollout]: ...
    def predict(
        self, frame: int | str, x: ArrayLike, phi: ArrayLike, return_std: bool = False
    ) -> Any: ...
    @property
    def provenance(self) -> dict[str, Any] | None: ...
    def add(
        self,
        demos: Sequence[Demonstration],
        config: TrainConfig | Mapping[str, Any] | None = None,
        warm_iter: int = 30,
    ) -> Model: ...
    def policy(self, rate: float | None = None) -> Policy: ...

@final
class TpGmmModel:
    """The TP-GMM baseline: plans a whole trajectory for fixed frames (no per-step policy)."""

    @staticmethod
    def load(path: _PathLike) -> TpGmmModel: ...
    def save(self, path: _PathLike) -> None: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> TpGmmModel: ...
    def __reduce__(self) -> tuple[Any, tuple[str]]: ...
    @property
    def method(self) -> Literal["tpgmm"]: ...
    @property
    def dim(self) -> int: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def components(self) -> int: ...
    @property
    def points(self) -> int: ...
    @property
    def reproduction(self) -> Literal["lqr", "gmr"]: ...
    @property
    def fit_info(self) -> dict[str, Any]: ...
    def rollout(self, start: ArrayLike, frames: _Frames) -> Rollout: ...
    def policy(self) -> NoReturn: ...

@final
class Rollout:
    """A generated trajectory, one row per step."""

    @property
    def positions(self) -> _FloatArray: ...
    @property
    def phi(self) -> _FloatArray: ...
    @property
    def alpha(self) -> _FloatArray: ...
    @property
    def variance(self) -> _FloatArray: ...
    @property
    def gripper(self) -> _FloatArray | None: ...
    @property
    def orientations(self) -> _FloatArray | None: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def steps(self) -> int: ...
    def __len__(self) -> int: ...

@final
class Policy:
    """The combined skill, stepped once per control tick; owns its workspace and phi."""

    def reset(self, phi: float = 0.0) -> None: ...
    @property
    def phi(self) -> float: ...
    @property
    def done(self) -> bool: ...
    @property
    def period(self) -> float: ...
    @property
    def dim(self) -> int: ...
    @property
    def frame_names(self) -> list[str]: ...
    def step(self, position: ArrayLike, frames: _Frames, phi: float | None = None) -> Step: ...

@final
class Step:
    """The result of one :meth:`Policy.step`."""

    @property
    def displacement(self) -> _FloatArray: ...
    @property
    def phi(self) -> float: ...
    @property
    def alpha(self) -> _FloatArray: ...
    @property
    def variance(self) -> _FloatArray: ...
    @property
    def std(self) -> float: ...
    @property
    def out_of_distribution(self) -> bool: ...
    @property
    def orientation(self) -> _FloatArray | None: ...
    @property
    def gripper(self) -> float | None: ...

@overload
def train(
    demos: Sequence[Demonstration],
    config: TrainConfig | Mapping[str, Any] | None = None,
    seed: int | None = None,
    method: Literal["tpgp"] = "tpgp",
    select: bool = False,
) -> Model: ...
@overload
def train(
    demos: Sequence[Demonstration],
    config: Mapping[str, Any] | None = None,
    seed: int | None = None,
    *,
    method: Literal["tpgmm"],
    select: Literal[False] = False,
) -> TpGmmModel: ...
def load(path: _PathLike) -> Model | TpGmmModel: ...
def read_demonstrations(
    paths: _PathLike | Sequence[_PathLike],
    pose_topic: str | None = None,
    frames: Sequence[str] | None = None,
    dim: int | None = None,
    *,
    pose_frame: str | None = None,
    gripper_topic: str | None = None,
    gripper_joint: str | None = None,
    max_samples: int = ...,
    max_messages: int = ...,
    max_record_bytes: int = ...,
    max_message_entries: int = ...,
    max_entries: int = ...,
    max_decoded_bytes: int = ...,
    check_crcs: bool = True,
) -> list[Demonstration]: ...
def read_scene(
    path: _PathLike,
    frames: Sequence[str] | None = None,
    dim: int | None = None,
    pose_topic: str | None = None,
    *,
    pose_frame: str | None = None,
) -> dict[str, Any]: ...
@final
class TaskSet:
    """A synthetic task: training demonstrations plus held-out test configurations."""

    @property
    def task(self) -> str: ...
    @property
    def dim(self) -> int: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def tolerance(self) -> float: ...
    @property
    def train(self) -> list[Demonstration]: ...
    @property
    def test(self) -> list[Demonstration]: ...
    def world_goals(self, frames: _Frames) -> _FloatArray: ...

def synth(task: str, n_train: int = 10, n_test: int = 20, seed: int = 0) -> TaskSet: ...
def suggest(
    model: Model,
    n: int = 5,
    candidates: int = 256,
    seed: int = 0,
    around: Demonstration | _Frames | None = None,
    box: Mapping[str, ArrayLike] | None = None,
    start: ArrayLike | None = None,
    radius: float = 0.25,
    min_separation: float = 0.1,
) -> list[dict[str, Any]]: ...
def frechet(a: ArrayLike, b: ArrayLike) -> float: ...
def goal_distances(positions: ArrayLike, frames: _Frames) -> _FloatArray: ...
def success(positions: ArrayLike, frames: _Frames, tol: float) -> bool: ...
def mann_whitney_u(a: ArrayLike, b: ArrayLike) -> dict[str, Any]: ...

def _model_from_json(text: str) -> Model: ...
def _tpgmm_from_json(text: str) -> TpGmmModel: ...

# Timing helpers of examples/python/bench_overhead.py (not part of the API).
def _bench_step(policy: Policy, position: ArrayLike, frames: _Frames, calls: int, phi: float = 0.5) -> float: ...
def _bench_rollout(
    model: Model,
    start: ArrayLike,
    frames: _Frames,
    max_steps: int | None = None,
    settle: int | None = None,
    settle_tolerance: float = 1e-3,
    repeats: int = 1,
) -> float: ...
