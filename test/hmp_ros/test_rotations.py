import math

import numpy as np
import pytest
import torch

from hmp_ros import rotations as rot

RNG = np.random.default_rng(7)


def random_matrices(n):
    q = RNG.normal(size=(n, 4))
    return rot.quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))


def assert_same_rotation(a, b, atol=1e-9):
    np.testing.assert_allclose(a, b, atol=atol)
    np.testing.assert_allclose(a @ np.swapaxes(a, -1, -2), np.broadcast_to(np.eye(3), a.shape),
                               atol=atol)


def test_matrices_are_rotations():
    m = rot.euler_xyz_to_matrix(RNG.uniform(-4, 4, (50, 3)))
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


def test_euler_chain_is_x_then_y_then_z():
    a, b, c = 0.3, -0.7, 1.1
    expected = (rot.expmap_to_matrix(np.array([a, 0, 0])) @ rot.expmap_to_matrix(np.array([0, b, 0]))
                @ rot.expmap_to_matrix(np.array([0, 0, c])))
    np.testing.assert_allclose(rot.euler_xyz_to_matrix(np.array([a, b, c])), expected, atol=1e-12)


@pytest.mark.parametrize('to_repr, from_repr', [
    (rot.matrix_to_euler_xyz, rot.euler_xyz_to_matrix),
    (rot.matrix_to_expmap, rot.expmap_to_matrix),
    (rot.matrix_to_quat, rot.quat_to_matrix),
])
def test_round_trips_through_each_representation(to_repr, from_repr):
    m = random_matrices(500)
    assert_same_rotation(from_repr(to_repr(m)), m)


def test_expmap_quat_round_trip_keeps_angle_in_range():
    e = RNG.normal(size=(300, 3))
    e *= (RNG.uniform(0, math.pi, 300) / np.linalg.norm(e, axis=1))[:, None]
    np.testing.assert_allclose(rot.quat_to_expmap(rot.expmap_to_quat(e)), e, atol=1e-9)


def test_zero_rotation_everywhere():
    zero = np.zeros(3)
    np.testing.assert_allclose(rot.expmap_to_matrix(zero), np.eye(3))
    np.testing.assert_allclose(rot.expmap_to_quat(zero), [1, 0, 0, 0])
    np.testing.assert_allclose(rot.matrix_to_expmap(np.eye(3)), zero, atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_euler_xyz(np.eye(3)), zero, atol=1e-12)


def test_zero_rotation_has_finite_gradients():
    e = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    (rot.expmap_to_quat(e).sum() + rot.expmap_to_matrix(e).sum()).backward()
    assert torch.isfinite(e.grad).all()
    # d(quat xyz)/d(expmap) is I/2 at zero.
    j = torch.autograd.functional.jacobian(lambda x: rot.expmap_to_quat(x)[1:], torch.zeros(3, dtype=torch.float64))
    np.testing.assert_allclose(j.numpy(), 0.5 * np.eye(3), atol=1e-12)


@pytest.mark.parametrize('angle', [math.pi - 1e-7, math.pi, math.pi - 1e-3])
def test_angles_near_pi(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    m = rot.expmap_to_matrix(axis * angle)
    back = rot.matrix_to_expmap(m)
    assert_same_rotation(rot.expmap_to_matrix(back), m)
    assert np.linalg.norm(back) == pytest.approx(angle, abs=1e-6)


@pytest.mark.parametrize('b', [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-9])
def test_gimbal_lock_of_euler_chain(b):
    m = rot.euler_xyz_to_matrix(np.array([0.4, b, -0.9]))
    angles = rot.matrix_to_euler_xyz(m)
    assert np.isfinite(angles).all()
    assert_same_rotation(rot.euler_xyz_to_matrix(angles), m, atol=1e-7)


def test_unwrap_picks_per_frame_the_branch_closest_to_the_frame_before():
    # The rule, one frame and one rotation at a time: of r + 2 pi k r/|r| (|k| <= 2)
    # the closest to the previous (already unwrapped) frame, k = 0 on ties and for
    # rotations of angle ~0. Batched along other axes, the result is the same.
    rng = np.random.default_rng(4)
    seq = rng.normal(0.0, 2.5, (12, 4, 3))
    seq[3, 1] = 0.0
    out = rot.unwrap_expmap(seq, axis=0)
    expected = seq.copy()
    for t in range(1, seq.shape[0]):
        for j in range(seq.shape[1]):
            r = seq[t, j]
            angle = np.linalg.norm(r)
            options = [r] if angle <= 1e-12 else \
                [r + 2 * np.pi * k * r / angle for k in (0, -2, -1, 1, 2)]
            dist = [np.linalg.norm(c - expected[t - 1, j]) for c in options]
            expected[t, j] = options[int(np.argmin(dist))]
    np.testing.assert_allclose(out, expected, atol=1e-12)
    moved = rot.unwrap_expmap(np.moveaxis(seq, 0, 1), axis=1)
    np.testing.assert_allclose(np.moveaxis(moved, 1, 0), out, atol=1e-12)
    assert rot.unwrap_expmap(seq[:1]).shape == (1, 4, 3)


def test_unwrap_makes_sequences_continuous():
    # A rotation about a fixed axis through +-pi: the canonical exp-map jumps.
    axis = np.array([0.0, 0.6, 0.8])
    angles = np.linspace(2.5, 4.0, 40)
    canonical = rot.matrix_to_expmap(rot.expmap_to_matrix(axis[None] * angles[:, None]))
    assert np.abs(np.diff(canonical, axis=0)).max() > 1.0
    unwrapped = rot.unwrap_expmap(canonical)
    assert np.abs(np.diff(unwrapped, axis=0)).max() < 0.05
    assert_same_rotation(rot.expmap_to_matrix(unwrapped), rot.expmap_to_matrix(canonical))


def test_tensors_keep_batch_shape_and_dtype():
    e = torch.randn(4, 5, 3, dtype=torch.float32)
    assert rot.expmap_to_matrix(e).shape == (4, 5, 3, 3)
    assert rot.expmap_to_quat(e).dtype == torch.float32


def _awkward_angles(n):
    # Random Euler angles and exp-maps, plus the cases the formulas branch on: the
    # zero rotation, tiny ones, angles at and near pi (and past it), gimbal lock.
    euler = RNG.uniform(-4, 4, (n, 3))
    euler[:4] = [[0, 0, 0], [1e-9, -2e-9, 0], [0.4, math.pi / 2, -0.9], [0.2, -math.pi / 2, 1.3]]
    axis = RNG.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    expmap = axis * RNG.uniform(0, 3 * math.pi, (n, 1))
    expmap[:5] = [[0, 0, 0], [1e-9, 0, 2e-9], axis[2] * math.pi, axis[3] * (math.pi - 1e-7),
                  axis[4] * (math.pi + 1e-3)]
    return euler, expmap


@pytest.mark.parametrize('fn, argument', [
    (rot.euler_xyz_to_expmap, 0), (rot.expmap_to_euler_xyz, 1),
    (rot.expmap_to_quat, 1), (rot.quat_to_expmap, 'quat'),
])
def test_numpy_twins_give_the_tensor_results(fn, argument):
    # numpy inputs take numpy twins of the formulas; they must give what the
    # tensor code gives (and the same rotation where both are on a branch edge).
    euler, expmap = _awkward_angles(400)
    x = rot.expmap_to_quat(torch.from_numpy(expmap)).numpy() if argument == 'quat' \
        else (euler, expmap)[argument]
    mine = fn(x)
    theirs = fn(torch.from_numpy(x)).numpy()
    assert mine.dtype == np.float64 and mine.shape == theirs.shape
    np.testing.assert_allclose(mine, theirs, atol=1e-9)
    assert fn(x.astype(np.float32)).dtype == np.float32
    assert fn(x.reshape(20, 20, -1)).shape == theirs.reshape(20, 20, -1).shape


def test_unwrap_keeps_the_tiny_rotations_and_the_first_frame_as_given():
    seq = RNG.normal(0.0, 2.5, (6, 2, 3))
    seq[2, 0] = [1e-14, 0.0, -2e-14]
    out = rot.unwrap_expmap(seq)
    np.testing.assert_array_equal(out[0], seq[0])
    np.testing.assert_array_equal(out[2, 0], seq[2, 0])
