"""A network-free differentiable rollout: constant velocity, delta as the control.

It has the shape of the network's decoder with delta (see
:mod:`hmp_ros.model.network`): the velocity fed at step k is the previous
one plus delta_k, and the state integrates it. With delta = 0 the human keeps
the last observed velocity. Useful as a stand-in predictor (no checkpoint)
and for exercising the optimiser with an exactly known model.
"""

from __future__ import annotations

import numpy as np
import torch

from hmp_ros.skeleton import STATE_DIM


class ConstantVelocityRollout:
    """``rollout(delta (T, 66)) -> states (T, 66)`` from the last observed state
    and velocity (exp-map layout, per frame)."""

    def __init__(self, last_state, velocity=None, dtype: torch.dtype = torch.float32):
        self.last_state = torch.as_tensor(np.asarray(last_state, dtype=np.float64), dtype=dtype).reshape(-1)
        if self.last_state.numel() != STATE_DIM:
            raise ValueError(f'last_state must have {STATE_DIM} values, got {self.last_state.numel()}')
        v = np.zeros(STATE_DIM) if velocity is None else np.asarray(velocity, dtype=np.float64)
        self.velocity = torch.as_tensor(v, dtype=dtype).reshape(-1)
        if self.velocity.numel() != STATE_DIM:
            raise ValueError(f'velocity must have {STATE_DIM} values, got {self.velocity.numel()}')

    @classmethod
    def from_history(cls, history, dtype: torch.dtype = torch.float32) -> 'ConstantVelocityRollout':
        """From observed states (H >= 2, 66): the last state and the last finite difference."""
        h = np.asarray(history, dtype=np.float64)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] != STATE_DIM:
            raise ValueError(f'history must be (H >= 2, {STATE_DIM}), got {h.shape}')
        return cls(h[-1], h[-1] - h[-2], dtype)

    def __call__(self, delta: torch.Tensor) -> torch.Tensor:
        if delta.dim() != 2 or delta.shape[1] != STATE_DIM:
            raise ValueError(f'delta must be (T, {STATE_DIM}), got {tuple(delta.shape)}')
        fed = self.velocity.to(delta.dtype) + torch.cumsum(delta, dim=0)
        return self.last_state.to(delta.dtype) + torch.cumsum(fed, dim=0)
