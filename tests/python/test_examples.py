"""The example scripts run (a smoke test: no timing or quality is checked here)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "python"


def run(script, *args, cwd):
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_quickstart(tmp_path):
    out = run("quickstart.py", "--output", tmp_path / "q.png", cwd=tmp_path)
    assert "held-out success:" in out and "rollout:" in out


def test_bench_overhead(tmp_path):
    out = run("bench_overhead.py", "--calls", 200, "--repeats", 1, "--rollout-steps", 150, "--json", tmp_path / "b.json", cwd=tmp_path)
    assert "policy.step" in out
    result = json.loads((tmp_path / "b.json").read_text())
    assert result["rollout_steps"] == 150 and result["step_rust_us"] > 0
