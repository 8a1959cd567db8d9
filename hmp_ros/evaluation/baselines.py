"""Prediction baselines in the exp-map state space."""

from __future__ import annotations

import numpy as np


def zero_velocity(observed: np.ndarray, horizon: int) -> np.ndarray:
    """Hold the last observed state. (W, H, 66) -> (W, horizon, 66)."""
    return np.repeat(observed[:, -1:], horizon, axis=1)


def constant_velocity(observed: np.ndarray, horizon: int) -> np.ndarray:
    """Extrapolate the last finite-difference velocity of every state value."""
    velocity = observed[:, -1] - observed[:, -2]
    steps = np.arange(1, horizon + 1, dtype=observed.dtype)[None, :, None]
    return observed[:, -1:] + steps * velocity[:, None]
