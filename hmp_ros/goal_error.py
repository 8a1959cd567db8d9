"""The goal error of a predicted future: how far its goal key point ends from the goal.

One definition for every producer of a :class:`~hmp_ros.online.Prediction`
(a cycle, a late answer, a plan's person), so that ``goal_error`` in
``/diagnostics`` means the same whichever made it.
"""

from __future__ import annotations

from typing import Optional

import numpy as np


def end_of_horizon_goal_error(key_points: np.ndarray, goal_index: int,
                              goal) -> Optional[float]:
    """Metres from key point ``goal_index`` at the last step of ``key_points``
    (T, K, 3) to ``goal`` (3 values; 2 compare x, y only, a base goal). None
    without a goal."""
    if goal is None:
        return None
    goal = np.asarray(goal, dtype=np.float64).reshape(-1)
    return float(np.linalg.norm(np.asarray(key_points)[-1, goal_index, :goal.size] - goal))
