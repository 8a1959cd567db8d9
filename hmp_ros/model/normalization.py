"""Input/output normalisation statistics of the motion network.

The network sees two things per step (see :mod:`hmp_ros.model.network`):

* the state without the base position, ``s[3:]`` (63 values: base rotation
  and the 20 joint exp-maps), and
* the finite-difference velocity of the whole state, ``s_t - s_{t-1}``
  (66 values, base velocity included).

Both are shifted and scaled with statistics of the *training* windows (after
the random vertical rotation of :mod:`hmp_ros.model.augmentation`, so the
base-velocity statistics are those the network actually meets). The same
velocity statistics de-normalise the network output. The statistics travel
inside the checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict

import numpy as np
import torch

from ..skeleton import STATE_DIM

STATE_INPUT_DIM = STATE_DIM - 3  # base position is never fed to the network
VELOCITY_DIM = STATE_DIM

# Lower bounds on the standard deviations: a channel that hardly moves in the
# training data (e.g. a joint the capture never rotates) must not turn tiny
# numerical noise at test time into huge network inputs.
STATE_STD_FLOOR = 1e-2
VELOCITY_STD_FLOOR = 1e-3


@dataclass
class Normalization:
    state_mean: np.ndarray  # (63,)
    state_std: np.ndarray  # (63,)
    velocity_mean: np.ndarray  # (66,)
    velocity_std: np.ndarray  # (66,)

    def __post_init__(self):
        expected = {'state_mean': STATE_INPUT_DIM, 'state_std': STATE_INPUT_DIM,
                    'velocity_mean': VELOCITY_DIM, 'velocity_std': VELOCITY_DIM}
        for name, size in expected.items():
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (size,):
                raise ValueError(f'normalisation {name} must have shape ({size},), '
                                 f'got {value.shape}')
            if not np.all(np.isfinite(value)):
                raise ValueError(f'normalisation {name} contains non-finite values')
            if name.endswith('std') and np.any(value <= 0):
                raise ValueError(f'normalisation {name} must be positive')
            setattr(self, name, value)

    @classmethod
    def identity(cls) -> 'Normalization':
        return cls(np.zeros(STATE_INPUT_DIM), np.ones(STATE_INPUT_DIM),
                   np.zeros(VELOCITY_DIM), np.ones(VELOCITY_DIM))

    @classmethod
    def from_windows(cls, windows: np.ndarray) -> 'Normalization':
        """Statistics of (W, L, 66) exp-map windows (already augmented)."""
        windows = np.asarray(windows, dtype=np.float64)
        if windows.ndim != 3 or windows.shape[-1] != STATE_DIM or windows.shape[1] < 2:
            raise ValueError(f'expected (W, L>=2, {STATE_DIM}) windows, got {windows.shape}')
        states = windows[:, :, 3:].reshape(-1, STATE_INPUT_DIM)
        velocity = np.diff(windows, axis=1).reshape(-1, VELOCITY_DIM)
        return cls(states.mean(0), np.maximum(states.std(0), STATE_STD_FLOOR),
                   velocity.mean(0), np.maximum(velocity.std(0), VELOCITY_STD_FLOOR))

    def to_dict(self) -> Dict[str, Any]:
        return {name: [float(x) for x in getattr(self, name)]
                for name in ('state_mean', 'state_std', 'velocity_mean', 'velocity_std')}

    @classmethod
    def from_dict(cls, data: Dict[str, Any]) -> 'Normalization':
        try:
            return cls(*(np.asarray(data[name], dtype=np.float64)
                         for name in ('state_mean', 'state_std', 'velocity_mean', 'velocity_std')))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'malformed normalisation statistics: {exc}') from None

    def tensors(self, dtype=torch.float32) -> Dict[str, torch.Tensor]:
        return {name: torch.tensor(getattr(self, name), dtype=dtype)
                for name in ('state_mean', 'state_std', 'velocity_mean', 'velocity_std')}

    def is_close(self, other: 'Normalization', tol: float = 1e-6) -> bool:
        return all(np.allclose(getattr(self, n), getattr(other, n), atol=tol, rtol=tol)
                   for n in ('state_mean', 'state_std', 'velocity_mean', 'velocity_std'))


