"""The typed stubs match the native module (mypy's stubtest), and every public name has a
docstring (what help() shows)."""

from __future__ import annotations

import importlib.util
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import tpgp

ALLOWLIST = Path(__file__).resolve().parents[2] / "crates" / "tpgp-py" / "stubtest-allowlist.txt"


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="mypy is not installed")
def test_stubs_match_runtime(tmp_path):
    cmd = [sys.executable, "-m", "mypy.stubtest", "tpgp._tpgp", "--allowlist", str(ALLOWLIST)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def public_objects():
    for name in tpgp.__all__:
        obj = getattr(tpgp, name)
        if inspect.ismodule(obj) or isinstance(obj, str):
            continue
        yield name, obj
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if not attr.startswith("_"):
                    yield f"{name}.{attr}", member
    for name in tpgp.metrics.__all__:
        yield f"metrics.{name}", getattr(tpgp.metrics, name)


def test_every_public_name_has_a_docstring():
    missing = [name for name, obj in public_objects() if not (getattr(obj, "__doc__", None) or "").strip()]
    assert missing == []
    assert "Parameters" in tpgp.train.__doc__ and "seed" in tpgp.train.__doc__
    assert tpgp.train.__text_signature__.startswith("(demos, config=None, seed=None, method=")
    assert "method" in tpgp.train.__doc__ and "tpgmm" in tpgp.load.__doc__
