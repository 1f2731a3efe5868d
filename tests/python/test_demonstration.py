"""tpgp.Demonstration: conversion from numpy, argument checking, getters."""

from __future__ import annotations

import numpy as np
import pytest

import tpgp


def test_basic_2d(demo_arrays):
    positions, frames = demo_arrays
    d = tpgp.Demonstration(positions, frames)
    assert d.dim == 2
    assert len(d) == positions.shape[0]
    assert d.frame_names == ["pick", "place"]
    np.testing.assert_array_equal(d.positions, positions)
    assert d.positions.dtype == np.float64 and d.positions.flags.c_contiguous
    np.testing.assert_array_equal(d.times, np.arange(len(positions), dtype=float))
    np.testing.assert_allclose(d.frame_poses, [frames["pick"], frames["place"]], atol=1e-15)
    assert set(d.frames) == {"pick", "place"}
    np.testing.assert_allclose(d.frames["place"], frames["place"], atol=1e-15)
    assert d.orientations is None and d.gripper is None
    assert "Demonstration(dim=2" in repr(d)


def test_any_contiguity_and_dtype_conversion(demo_arrays):
    positions, frames = demo_arrays
    ref = tpgp.Demonstration(positions, frames)
    fortran = np.asfortranarray(positions)
    strided = np.repeat(positions, 2, axis=0)[::2]
    transposed = np.ascontiguousarray(positions.T).T
    big_endian = positions.astype(">f8")
    for variant in (fortran, strided, transposed, big_endian, positions.astype(np.float32), positions.tolist()):
        d = tpgp.Demonstration(variant, frames)
        np.testing.assert_allclose(d.positions, ref.positions, rtol=1e-6)
    ints = np.round(positions * 10).astype(np.int32)
    d = tpgp.Demonstration(ints, frames)
    np.testing.assert_array_equal(d.positions, ints.astype(float))
    # Frames as a sequence in frame order, and as an (m, 3) array.
    seq = tpgp.Demonstration(positions, [frames["pick"], frames["place"]])
    assert seq.frame_names == ["frame1", "frame2"]
    arr = tpgp.Demonstration(positions, np.array([frames["pick"], frames["place"]]), frame_names=["a", "b"])
    assert arr.frame_names == ["a", "b"]
    np.testing.assert_allclose(arr.frame_poses, ref.frame_poses)


def test_3d_with_channels():
    t = np.linspace(0.0, 2.0, 20)
    positions = np.stack([t, np.sin(t), 0.1 * t], axis=1)
    frames = {"obj": [0.5, 0.2, 0.1, 0.0, 0.0, 0.0, 2.0]}  # quaternion normalised
    q = np.tile([0.0, 0.0, 0.0, 1.0], (20, 1))
    g = np.linspace(0, 1, 20)
    d = tpgp.Demonstration(positions, frames, times=t, orientations=q, gripper=g)
    assert d.dim == 3
    np.testing.assert_allclose(d.frames["obj"], [0.5, 0.2, 0.1, 0, 0, 0, 1.0])
    np.testing.assert_allclose(d.orientations, q)
    np.testing.assert_allclose(d.gripper, g)
    np.testing.assert_allclose(d.times, t)
    assert d.frame_poses.shape == (1, 7)
    assert "orientations" in repr(d) and "gripper" in repr(d)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros(5), r"positions: expected a \(T, 2\) or \(T, 3\) float array, got shape \(5,\)"),
        (np.zeros((5, 4)), r"positions: .*got shape \(5, 4\)"),
        (np.zeros((2, 3, 2)), r"positions: .*got shape \(2, 3, 2\)"),
        ([[0.0, 1.0], [2.0]], r"positions: expected a \(T, 2\) or \(T, 3\) float array"),
    ],
)
def test_bad_position_shapes(demo_arrays, bad, match):
    _, frames = demo_arrays
    with pytest.raises(ValueError, match=match):
        tpgp.Demonstration(bad, frames)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 2), dtype=bool),
        np.zeros((10, 2), dtype=complex),
        np.array([["a", "b"]] * 10),
        np.array([[object(), object()]] * 10),
    ],
)
def test_bad_position_dtypes(demo_arrays, bad):
    _, frames = demo_arrays
    with pytest.raises(TypeError, match=r"positions: expected a \(T, 2\) or \(T, 3\) float array, got an array of dtype"):
        tpgp.Demonstration(bad, frames)


def test_bad_frames(demo_arrays):
    positions, frames = demo_arrays
    with pytest.raises(ValueError, match=r"frames\['pick'\]: expected a 2D pose \[x, y, yaw\] \(3 values\), .*got shape \(7,\)"):
        tpgp.Demonstration(positions, {"pick": np.zeros(7), "place": frames["place"]})
    with pytest.raises(ValueError, match=r"frames: expected a dict of frame name -> pose or an \(m, 3\) array"):
        tpgp.Demonstration(positions, np.zeros(3))
    with pytest.raises(TypeError, match="frames: expected frame names"):
        tpgp.Demonstration(positions, {1: frames["pick"]})
    with pytest.raises(tpgp.TpgpError, match=r"frames\['pick'\]: pose has a non-finite yaw"):
        tpgp.Demonstration(positions, {"pick": [0.0, 0.0, np.nan]})
    with pytest.raises(tpgp.TpgpError, match=r"frames\[0\]: quaternion .* has norm"):
        tpgp.Demonstration(np.zeros((10, 3)) + np.arange(10)[:, None], [[0, 0, 0, 0, 0, 0, 0]])
    with pytest.raises(ValueError, match="frame_names: expected 2 names"):
        tpgp.Demonstration(positions, [frames["pick"], frames["place"]], frame_names=["a"])
    with pytest.raises(ValueError, match="frame_names: give names either"):
        tpgp.Demonstration(positions, frames, frame_names=["a", "b"])
    with pytest.raises(ValueError, match="duplicate frame name"):
        tpgp.Demonstration(positions, [frames["pick"], frames["place"]], frame_names=["a", "a"])


def test_bad_channels(demo_arrays):
    positions, frames = demo_arrays
    n = len(positions)
    with pytest.raises(ValueError, match=rf"times: expected a \({n},\) float array, got shape \(3,\)"):
        tpgp.Demonstration(positions, frames, times=[0.0, 1.0, 2.0])
    with pytest.raises(tpgp.TpgpError, match="times must strictly increase"):
        tpgp.Demonstration(positions, frames, times=np.zeros(n))
    with pytest.raises(ValueError, match=rf"gripper: expected a \({n},\) float array"):
        tpgp.Demonstration(positions, frames, gripper=np.zeros((n, 1)))
    with pytest.raises(ValueError, match=rf"orientations: expected a \({n}, 4\) float array"):
        tpgp.Demonstration(positions, frames, orientations=np.zeros((n, 3)))
    with pytest.raises(ValueError, match=r"orientations\[0\]: expected a finite quaternion"):
        tpgp.Demonstration(positions, frames, orientations=np.zeros((n, 4)))


def test_core_validation_messages(demo_arrays):
    positions, frames = demo_arrays
    with pytest.raises(tpgp.TpgpError, match="at least 5 are needed"):
        tpgp.Demonstration(positions[:3], frames)
    bad = positions.copy()
    bad[4, 1] = np.inf
    with pytest.raises(tpgp.TpgpError, match=r"positions\[4\] is not finite"):
        tpgp.Demonstration(bad, frames)
    with pytest.raises(tpgp.TpgpError, match="never moves"):
        tpgp.Demonstration(np.ones((10, 2)), frames)
    with pytest.raises(tpgp.TpgpError, match="no task frames"):
        tpgp.Demonstration(positions, {})
    # TpgpError is a ValueError, so generic handlers catch it.
    assert issubclass(tpgp.TpgpError, ValueError)
    assert issubclass(tpgp.TpgpIOError, OSError) and issubclass(tpgp.TpgpIOError, tpgp.TpgpError)


def test_immutable(demo_arrays):
    positions, frames = demo_arrays
    d = tpgp.Demonstration(positions, frames)
    out = d.positions
    out[0, 0] = 99.0  # a copy: the demonstration is unchanged
    assert d.positions[0, 0] == positions[0, 0]
    positions[0, 0] = 42.0  # the input was copied too
    assert d.positions[0, 0] != 42.0
