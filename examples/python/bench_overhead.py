"""Python call overhead of the tpgp wheel (a benchmark, not a test).

Measures, on one trained model and one frame configuration:

1. ``policy.step`` called from a Python loop vs the same core ``Policy::step`` in a Rust loop
   (``tpgp._tpgp._bench_step``): the difference is the binding's per-call overhead (argument
   conversion, the Step object and its arrays). Target: under 3 us.
2. A 1,000-step ``model.rollout`` called from Python vs the core ``rollout`` timed in Rust
   (``tpgp._tpgp._bench_rollout``, no conversion to numpy). Target: within 1.2x.

Run from the repository root against a release wheel (``scripts/test-python.sh`` installs one
into target/py-venv)::

    target/py-venv/bin/python examples/python/bench_overhead.py [--model MODEL] [--json out.json]

Timing is the best of several repeats (least disturbed by other load on the machine).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

import tpgp
from tpgp import _tpgp

DATA = Path(__file__).resolve().parents[2] / "data" / "two_frame"


def get_model(path: Path | None):
    """A model, and a held-out configuration (frames dict, start) to time it on."""
    if (DATA / "train").is_dir():
        demos = tpgp.read_demonstrations(DATA / "train")
        held_out = tpgp.read_demonstrations(sorted((DATA / "test").glob("*.mcap"))[0])[0]
        origin = f"trained on {DATA / 'train'} (default config)"
    else:
        tasks = tpgp.synth("two_frame", n_train=10, n_test=1, seed=0)
        demos, held_out = tasks.train, tasks.test[0]
        origin = "trained on tpgp.synth('two_frame')"
    if path is not None:
        model, origin = tpgp.load(path), f"loaded {path}"
    else:
        model = tpgp.train(demos, seed=0)
    return model, origin, held_out.frames, held_out.positions[0]


def best_of(repeats, fn):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, help="model file (default: train one on data/two_frame)")
    parser.add_argument("--calls", type=int, default=20000, help="step calls per repeat")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--rollout-steps", type=int, default=1000)
    parser.add_argument("--json", type=Path, help="also write the numbers here")
    args = parser.parse_args()

    model, origin, frames_dict, position = get_model(args.model)
    print(f"model: {model} ({origin})")
    frames = np.array([frames_dict[n] for n in model.frame_names], dtype=np.float64)
    phi = 0.3
    policy = model.policy()
    n = args.calls

    # 1. One step: Rust loop vs Python loop, identical input.
    rust_step = min(_tpgp._bench_step(policy, position, frames, n, phi=phi) for _ in range(args.repeats))

    step = policy.step

    def py_loop_array():
        for _ in range(n):
            step(position, frames, phi)

    def py_loop_dict():
        for _ in range(n):
            step(position, frames_dict, phi)

    def py_empty_loop():
        for _ in range(n):
            pass

    empty = best_of(args.repeats, py_empty_loop) / n
    py_step = best_of(args.repeats, py_loop_array) / n
    py_step_dict = best_of(args.repeats, py_loop_dict) / n

    # 2. A rollout of exactly `rollout_steps` steps: run to phi = 1 (or stop at the cap when the
    # skill takes longer at the demonstrations' rate), then settle with tolerance 0.
    start = position
    natural = model.rollout(start, frames).steps
    settle = max(args.rollout_steps - natural, 0)
    kw = {"max_steps": min(natural, args.rollout_steps), "settle": settle, "settle_tolerance": 0.0}
    steps = model.rollout(start, frames, **kw).steps
    rust_roll = min(_tpgp._bench_rollout(model, start, frames, repeats=1, **kw) for _ in range(args.repeats))
    py_roll = best_of(args.repeats, lambda: model.rollout(start, frames, **kw))

    us = 1e6
    print(f"\nmachine: {platform.machine()} {platform.python_implementation()} {platform.python_version()}")
    print(f"policy.step, {n} calls x {args.repeats} repeats (best):")
    print(f"  Rust loop (core Policy::step)      {rust_step * us:8.3f} us/call")
    print(f"  Python loop, frames as array       {py_step * us:8.3f} us/call   overhead {(py_step - rust_step) * us:6.3f} us")
    print(f"  Python loop, frames as dict        {py_step_dict * us:8.3f} us/call   overhead {(py_step_dict - rust_step) * us:6.3f} us")
    print(f"  (empty Python loop iteration       {empty * us:8.3f} us)")
    print(f"model.rollout, {steps} steps ({natural} to phi = 1, then settle):")
    print(f"  Rust (core rollout)                {rust_roll * 1e3:8.3f} ms")
    print(f"  Python model.rollout               {py_roll * 1e3:8.3f} ms   ratio {py_roll / rust_roll:5.3f}")

    result = {
        "model": repr(model),
        "step_rust_us": rust_step * us,
        "step_python_array_us": py_step * us,
        "step_python_dict_us": py_step_dict * us,
        "step_overhead_array_us": (py_step - rust_step) * us,
        "step_overhead_dict_us": (py_step_dict - rust_step) * us,
        "rollout_steps": steps,
        "rollout_rust_ms": rust_roll * 1e3,
        "rollout_python_ms": py_roll * 1e3,
        "rollout_ratio": py_roll / rust_roll,
    }
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
