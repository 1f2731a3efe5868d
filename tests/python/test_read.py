"""tpgp.read_demonstrations on the shipped MCAP sets, and its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tpgp

DATA = Path(__file__).resolve().parents[2] / "data"
pytestmark = pytest.mark.skipif(not (DATA / "two_frame" / "train").is_dir(), reason=f"shipped data missing: {DATA}")


def test_read_directory_and_files():
    demos = tpgp.read_demonstrations(DATA / "two_frame" / "train")
    files = sorted((DATA / "two_frame" / "train").glob("*.mcap"))
    assert len(demos) == len(files) > 0
    d = demos[0]
    assert d.dim == 2 and d.frame_names == ["frame1", "frame2"]
    assert d.positions.shape == (len(d), 2) and d.times.shape == (len(d),)
    one = tpgp.read_demonstrations(str(files[0]))
    np.testing.assert_array_equal(one[0].positions, d.positions)
    several = tpgp.read_demonstrations(files[:2])
    assert len(several) == 2
    # The frames option picks and orders frames.
    swapped = tpgp.read_demonstrations(files[0], frames=["frame2", "frame1"])[0]
    assert swapped.frame_names == ["frame2", "frame1"]
    np.testing.assert_array_equal(swapped.frame_poses, d.frame_poses[::-1])


def test_read_3d_with_channels():
    d = tpgp.read_demonstrations(sorted((DATA / "pick_place" / "train").glob("*.mcap"))[0])[0]
    assert d.dim == 3 and d.frame_names == ["object", "place"]
    assert d.frame_poses.shape == (2, 7)
    assert d.gripper is not None and d.gripper.shape == (len(d),)


def test_read_errors(tmp_path):
    with pytest.raises(tpgp.TpgpFileNotFoundError, match="nope.mcap") as info:
        tpgp.read_demonstrations(tmp_path / "nope.mcap")
    assert isinstance(info.value, FileNotFoundError)
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    with pytest.raises(tpgp.TpgpError, match="notes.mcap") as info:
        tpgp.read_demonstrations(not_mcap)
    assert not isinstance(info.value, OSError)
    good = sorted((DATA / "two_frame" / "train").glob("*.mcap"))[0]
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(tpgp.TpgpError, match="truncated.mcap"):
        tpgp.read_demonstrations(truncated)
    with pytest.raises(tpgp.TpgpError, match="frame 'shelf' not found"):
        tpgp.read_demonstrations(good, frames=["shelf"])
    with pytest.raises(tpgp.TpgpError, match="/nope"):
        tpgp.read_demonstrations(good, pose_topic="/nope")
    with pytest.raises(TypeError, match="paths: expected a path or a sequence of paths"):
        tpgp.read_demonstrations(3)
    with pytest.raises(TypeError):
        tpgp.read_demonstrations(good, frames="frame1")  # a str is not a list of names


def test_errors_name_python_arguments():
    """A Python user is told about read_demonstrations' arguments, not the CLI's flags."""
    good = sorted((DATA / "two_frame" / "train").glob("*.mcap"))[0]
    with pytest.raises(tpgp.TpgpError, match=r"max_samples=") as info:
        tpgp.read_demonstrations(good, max_samples=5)
    assert "--max-samples" not in str(info.value)
    with pytest.raises(tpgp.TpgpError, match=r"max_messages=") as info:
        tpgp.read_demonstrations(good, max_messages=3)
    assert "--" not in str(info.value)
    # Within the limits the same file reads as before.
    assert len(tpgp.read_demonstrations(good, max_samples=100_000)[0]) > 5
