import math

import numpy as np
import pytest
import torch

from hmp_ros import rotations
from hmp_ros.model.loss import frame_losses, motion_loss


def random_quats(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(n, 4, generator=g, dtype=torch.float64)
    return q / q.norm(dim=-1, keepdim=True)


def test_quat_distance_zero_at_equality_and_sign_invariant():
    q = random_quats(100)
    assert torch.allclose(rotations.quat_distance(q, q), torch.zeros(100, dtype=q.dtype))
    assert torch.allclose(rotations.quat_distance(q, -q), torch.zeros(100, dtype=q.dtype))
    p = random_quats(100, seed=1)
    d = rotations.quat_distance(p, q)
    assert torch.allclose(d, rotations.quat_distance(-p, q))
    assert torch.allclose(d, rotations.quat_distance(p, -q))
    assert torch.allclose(d, rotations.quat_distance(q, p))  # symmetric
    assert (d > 0).all() and (d <= math.sqrt(2) + 1e-12).all()


def test_quat_distance_grows_with_angle():
    axis = torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64)
    axis = axis / axis.norm()
    angles = torch.linspace(0, math.pi, 20, dtype=torch.float64)
    q0 = rotations.expmap_to_quat(torch.zeros(3, dtype=torch.float64))
    d = rotations.quat_distance(rotations.expmap_to_quat(angles[:, None] * axis), q0)
    assert torch.all(d[1:] > d[:-1])
    # |q - q0| = 2 sin(angle / 4) for quaternions of the same hemisphere.
    assert torch.allclose(d, 2 * torch.sin(angles / 4), atol=1e-12)


def test_loss_is_zero_for_the_same_rotation_on_another_branch():
    rng = np.random.default_rng(0)
    states = torch.from_numpy(rng.normal(scale=0.8, size=(4, 7, 66)))
    other = states.clone()
    rot = other[..., 3:].reshape(4, 7, 21, 3)
    # r and r + 2 pi r/|r| are the same rotation; their quaternions differ in sign.
    rot += 2 * math.pi * rot / rot.norm(dim=-1, keepdim=True)
    other[..., 3:] = rot.reshape(4, 7, 63)
    assert motion_loss(other, states).item() == pytest.approx(0.0, abs=1e-9)
    assert motion_loss(states, states).item() == 0.0


def test_loss_terms_position_squared_and_angles():
    target = torch.zeros(1, 1, 66, dtype=torch.float64)
    pred = target.clone()
    pred[..., 0] = 0.3
    pred[..., 1] = -0.4  # 0.5 m off: squared error 0.25
    assert frame_losses(pred, target).item() == pytest.approx(0.25)
    assert frame_losses(pred, target, position_weight=4.0).item() == pytest.approx(1.0)
    pred = target.clone()
    pred[..., 3 + 5] = 0.7  # one rotation off by 0.7 rad
    assert frame_losses(pred, target).item() == pytest.approx(2 * math.sin(0.7 / 4))


def test_loss_rejects_mismatched_shapes():
    with pytest.raises(ValueError):
        motion_loss(torch.zeros(2, 3, 66), torch.zeros(2, 4, 66))
    with pytest.raises(ValueError):
        motion_loss(torch.zeros(2, 3, 65), torch.zeros(2, 3, 65))
