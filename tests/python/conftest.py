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
