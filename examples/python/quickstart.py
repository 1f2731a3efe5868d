"""tpgp quickstart: read demonstrations, train, roll out on a held-out configuration, plot.

Run from the repository root after installing the wheel (``pip install ./crates/tpgp-py
matplotlib``)::

    python examples/python/quickstart.py                 # writes quickstart.png
    python examples/python/quickstart.py --show          # and opens a window

It reads the shipped MCAP set ``data/two_frame`` (train/ and test/ plus task.json with the goals
and the success tolerance). Without it (e.g. outside a checkout) it generates the same task with
``tpgp.synth``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tpgp

DATA = Path(__file__).resolve().parents[2] / "data" / "two_frame"


def load_task(data: Path):
    """Training demonstrations, held-out demonstrations, and a goal function + tolerance."""
    if (data / "train").is_dir():
        task = json.loads((data / "task.json").read_text())
        train = tpgp.read_demonstrations(data / "train")
        test = tpgp.read_demonstrations(data / "test")

        def goals(demo):
            # Goals are points in frame coordinates; 2D poses are [x, y, yaw].
            out = []
            for g in task["goals"]:
                x, y, yaw = demo.frames[g["frame"]]
                lx, ly = g["local"][:2]
                out.append([x + np.cos(yaw) * lx - np.sin(yaw) * ly, y + np.sin(yaw) * lx + np.cos(yaw) * ly])
            return np.array(out)

        return train, test, goals, task["tolerance"], f"{data} (MCAP)"
    tasks = tpgp.synth("two_frame", n_train=10, n_test=20, seed=0)
    return tasks.train, tasks.test, lambda d: tasks.world_goals(d.frames), tasks.tolerance, "tpgp.synth('two_frame')"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA, help="task folder with train/, test/, task.json")
    parser.add_argument("--test-index", type=int, default=0, help="which held-out configuration to roll out")
    parser.add_argument("--output", type=Path, default=Path("quickstart.png"))
    parser.add_argument("--show", action="store_true", help="open a window as well")
    args = parser.parse_args()

    train, test, goals, tolerance, source = load_task(args.data)
    print(f"{len(train)} training demonstrations, {len(test)} held-out, from {source}")
    print("frames:", train[0].frame_names)

    t0 = time.perf_counter()
    model = tpgp.train(train, seed=0)
    print(f"trained in {time.perf_counter() - t0:.1f} s: {model}")

    # A configuration no demonstration in the training set had: the test demonstration's frames
    # and start. The rollout is compared with that (unseen) demonstration.
    held_out = test[args.test_index]
    rollout = model.rollout(held_out.positions[0], held_out.frames, settle=200)
    g = goals(held_out)
    dist = tpgp.metrics.goal_distances(rollout.positions, g)
    ok = tpgp.metrics.success(rollout.positions, g, tolerance)
    fr = tpgp.metrics.frechet(rollout.positions, held_out.positions)
    print(f"rollout: {rollout.steps} steps, goal distances {np.round(dist, 3)}, success={ok}, Frechet={fr:.3f}")

    # Success over every held-out configuration.
    wins = 0
    for d in test:
        r = model.rollout(d.positions[0], d.frames, settle=200)
        wins += tpgp.metrics.success(r.positions, goals(d), tolerance)
    print(f"held-out success: {wins}/{len(test)}")

    try:
        import matplotlib

        if not args.show:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed; skipping the plot (pip install matplotlib)")
        return

    fig, ax = plt.subplots(figsize=(8, 7))
    for d in train:
        ax.plot(*d.positions.T, color="0.8", lw=1, zorder=1)
    ax.plot([], [], color="0.8", lw=1, label="training demonstrations")
    ax.plot(*held_out.positions.T, "k--", lw=1, label="held-out demonstration", zorder=2)
    # Colour the rollout by the relevance of the first frame (1 = frame 1 drives the motion).
    relevance = rollout.alpha[:, 0]
    sc = ax.scatter(*rollout.positions.T, c=relevance, cmap="coolwarm_r", vmin=0, vmax=1, s=10, zorder=3, label="rollout")
    fig.colorbar(sc, ax=ax, label=f"relevance of {model.frame_names[0]}")
    for name, pose in held_out.frames.items():
        x, y, yaw = pose
        ax.annotate("", xy=(x + np.cos(yaw), y + np.sin(yaw)), xytext=(x, y), arrowprops={"arrowstyle": "->", "lw": 2})
        ax.plot(x, y, "s", ms=9, color="tab:green", zorder=4)
        ax.text(x + 0.3, y + 0.3, name)
    ax.plot(*held_out.positions[0], "o", color="k", label="start")
    ax.set_aspect("equal")
    ax.legend(loc="best")
    ax.set_title(f"TPGP rollout on a held-out configuration (success={ok})")
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"plot: {args.output}")
    if args.show:
        plt.show()


if __name__ == "__main__":
    main()
