"""The training loss of the seed paper (section "Human Model").

Per frame: squared error of the base position (metres²) plus, for the base
rotation and each of the 20 joints, the quaternion distance
``min(|q' - q|, |q' + q|)`` (:func:`hmp_ros.rotations.quat_distance`, which
does not care about the sign ambiguity of quaternions) of the exp-maps
converted with :func:`hmp_ros.rotations.expmap_to_quat`. The paper sums over
the batch and the full window; here it is averaged over frames and windows
(a constant factor), with an optional weight on the position term
(``position_weight = 1`` is the paper's loss).
"""

from __future__ import annotations

import torch

from .. import rotations
from ..skeleton import NUM_ROTATIONS, STATE_DIM


def frame_losses(predicted: torch.Tensor, target: torch.Tensor,
                 position_weight: float = 1.0) -> torch.Tensor:
    """(..., 66) exp-map states -> (...) per-frame loss."""
    if predicted.shape != target.shape or predicted.shape[-1] != STATE_DIM:
        raise ValueError(f'loss needs two (..., {STATE_DIM}) tensors of the same shape, '
                         f'got {tuple(predicted.shape)} and {tuple(target.shape)}')
    position = ((predicted[..., :3] - target[..., :3]) ** 2).sum(-1)
    shape = predicted.shape[:-1] + (NUM_ROTATIONS, 3)
    q_pred = rotations.expmap_to_quat(predicted[..., 3:].reshape(shape))
    q_true = rotations.expmap_to_quat(target[..., 3:].reshape(shape))
    angular = rotations.quat_distance(q_pred, q_true).sum(-1)
    return position_weight * position + angular


def motion_loss(predicted: torch.Tensor, target: torch.Tensor,
                position_weight: float = 1.0) -> torch.Tensor:
    """Mean of :func:`frame_losses` over all frames and windows (a scalar)."""
    return frame_losses(predicted, target, position_weight).mean()
