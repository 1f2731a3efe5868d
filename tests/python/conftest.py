"""Shared fixtures: small synthetic demonstrations built with numpy only."""

from __future__ import annotations

import numpy as np
import pytest


def two_frame_demo(start, pick, place, samples=60):
    """A 2D reach: start -> pick frame origin -> place frame origin, with frames as a dict."""
    start, pick, place = (np.asarray(v, dtype=float) for v in (start, pick, place))
    half = samples // 2
    s = np.linspace(0.0, 1.0, half)[:, None]
    leg1 = start + s * (pick[:2] - start)
    leg2 = pick[:2] + s * (place[:2] - pick[:2])
    positions = np.vstack([leg1, leg2[1:]])
    return positions, {"pick": pick, "place": place}


@pytest.fixture
def demo_arrays():
    return two_frame_demo([0.0, 0.0], [1.0, 0.5, 0.3], [2.0, -0.5, -0.2])


# Small but real training settings, so the suite trains in seconds on a release wheel.
FAST_CONFIG = {
    "phi_grid": 50,
    "align": {"samples": 50},
    "gp": {"inducing": 20, "max_iter": 40},
    "classifier": {"max_iter": 100},
    "split": {"cross_fit": {"folds": 3}},
}


@pytest.fixture(scope="session")
def two_frame_set():
    import tpgp

    return tpgp.synth("two_frame", n_train=5, n_test=3, seed=11)


@pytest.fixture(scope="session")
def trained(two_frame_set):
    import tpgp

    return tpgp.train(two_frame_set.train, config=FAST_CONFIG, seed=0)


def ticks_during(fn):
    """How often the calling thread ran Python code while `fn` ran in another thread.

    The worker notes the time just before and after `fn`; this thread spins recording
    timestamps. If `fn` held the GIL throughout, no timestamp can fall strictly inside.
    """
    import threading
    import time

    span = {}
    done = threading.Event()

    def work():
        span["enter"] = time.perf_counter_ns()
        span["result"] = fn()
        span["exit"] = time.perf_counter_ns()
        done.set()

    stamps = []
    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        stamps.append(time.perf_counter_ns())
    t.join()
    return sum(span["enter"] < s < span["exit"] for s in stamps), span["result"]
