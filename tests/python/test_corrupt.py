"""Corrupted inputs through the Python API: 1,000 seeded bit flips and 1,000 seeded truncations
of real MCAP files and of the golden model file. Each case either raises a TpgpError (the
only exception type allowed; a pyo3 PanicException derives from BaseException and would fail
the test) or, when the damage happened to be harmless, returns valid data: finite positions,
increasing times, a rollout with finite positions."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest

import tpgp

ROOT = Path(__file__).resolve().parents[2]
# Real recordings of every encoding and layout the reader takes (shared with the Rust test).
MCAP_FILES = [
    line.strip()
    for line in (ROOT / "tests/corrupt-inputs.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#")
]
MODEL_FILE = "tests/golden/model-v1.json"
CASES = int(os.environ.get("TPGP_CORRUPT_CASES", "1000"))
FRAMES = {"frame1": [5.1, 4.76, -0.25], "frame2": [1.8, 8.23, 1.8]}


def corrupt(data: bytes, kind: str, i: int) -> bytes:
    """Case i of kind: deterministic in (kind, i)."""
    rng = random.Random(f"{kind}-{i}")
    if kind == "bitflip":
        out = bytearray(data)
        for _ in range(rng.randint(1, 3)):
            at = rng.randrange(len(out))
            out[at] ^= 1 << rng.randrange(8)
        return bytes(out)
    return data[: rng.randrange(len(data))]


def test_corruptions_are_deterministic():
    data = (ROOT / MCAP_FILES[0]).read_bytes()
    assert corrupt(data, "bitflip", 3) == corrupt(data, "bitflip", 3)
    assert len(corrupt(data, "truncate", 3)) < len(data)
    assert sum(corrupt(data, "bitflip", i) != data for i in range(50)) > 45


@pytest.mark.parametrize("kind", ["bitflip", "truncate"])
def test_corrupted_mcap_raises_or_reads_valid(kind, tmp_path):
    originals = [(ROOT / f).read_bytes() for f in MCAP_FILES]
    path = tmp_path / "corrupt.mcap"
    valid = 0
    for i in range(CASES):
        path.write_bytes(corrupt(originals[i % len(originals)], kind, i))
        try:
            demos = tpgp.read_demonstrations(path)
        except tpgp.TpgpError as e:
            assert "corrupt.mcap" in str(e), f"case {i}: {e}"
            continue
        valid += 1
        assert len(demos) == 1, f"case {i}"
        d = demos[0]
        assert np.isfinite(d.positions).all(), f"case {i}"
        assert (np.diff(d.times) > 0).all(), f"case {i}: times not increasing"
    print(f"{kind}: {CASES} MCAP cases, {valid} read as valid")


@pytest.mark.parametrize("kind", ["bitflip", "truncate"])
def test_corrupted_model_raises_or_rolls_out_valid(kind, tmp_path):
    original = (ROOT / MODEL_FILE).read_bytes()
    path = tmp_path / "corrupt.json"
    valid = 0
    for i in range(CASES):
        damaged = corrupt(original, kind, i)
        path.write_bytes(damaged)
        try:
            model = tpgp.load(path)
            r = model.rollout([0.0, 0.0], FRAMES)
        except tpgp.TpgpError as e:
            assert str(e), f"case {i}"
            continue
        valid += 1
        assert np.isfinite(r.positions).all(), f"case {i}: non-finite rollout"
        # The text route must agree with the file route.
        text = damaged.decode("utf-8")
        assert tpgp.Model.from_json(text).to_json() == model.to_json(), f"case {i}"
    print(f"{kind}: {CASES} model cases, {valid} loaded and rolled out")
