"""How well a trajectory reached its goals (the paper's section V metrics).

``frames`` (the goals) may be frame poses (a dict ``name -> pose`` or an ``(m, 3)`` / ``(m, 7)``
array; each frame's origin is a goal) or goal points as an ``(m, dim)`` array.
"""

from __future__ import annotations

from ._tpgp import frechet, goal_distances, mann_whitney_u, success

__all__ = ["frechet", "goal_distances", "mann_whitney_u", "success"]
