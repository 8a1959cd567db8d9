import numpy as np
import pytest
import torch

from hmp_ros import state as state_layout
from hmp_ros.kinematics import HumanModel
from hmp_ros.skeleton import DEFAULT_OFFSETS, KEY_POINTS, STATE_NAMES


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(-np.pi, np.pi, (n, 66))
    s[:, :3] = rng.uniform(-3, 3, (n, 3))
    return s


def test_urdf_has_the_66_joints_in_spec_order_and_loads_in_pinocchio():
    human = HumanModel.from_urdf_string(HumanModel.default().to_urdf())
    model = human.pinocchio_model
    assert model.nq == 66 and model.nv == 66
    for name in STATE_NAMES:
        assert model.existJointName(name), name
    for joint, offset in DEFAULT_OFFSETS.items():
        np.testing.assert_allclose(human.offsets[joint], offset, atol=1e-9)


def test_torch_kinematics_matches_pinocchio_on_random_states():
    human = HumanModel.from_urdf_string(HumanModel.default().to_urdf())
    states = random_states(200)
    ours = human.joint_positions(states, 'urdf')
    reference = human.pinocchio_joint_positions(states)
    assert np.abs(ours - reference).max() < 1e-5


def test_exp_map_states_give_the_same_key_points():
    human = HumanModel.default()
    states = random_states(50, seed=1)
    from_urdf = human.key_points(states)
    expmap = torch.from_numpy(state_layout.urdf_to_expmap(states))
    from_expmap = human.torch_key_points(expmap, 'expmap').numpy()
    np.testing.assert_allclose(from_expmap, from_urdf, atol=1e-9)


def test_public_key_points_api():
    human = HumanModel.from_urdf_string(HumanModel.default().to_urdf())
    zero = np.zeros((1, 66))
    points = human.key_points(zero)
    assert points.shape == (1, 9, 3)
    named = dict(zip(KEY_POINTS, points[0]))
    np.testing.assert_allclose(named['pelvis'], 0.0)      # the base origin
    # Zero pose: arms stretched sideways, left at +X; knees below the hips.
    assert named['lWrist'][0] > 0.6 and named['rWrist'][0] < -0.6
    np.testing.assert_allclose(named['lKnee'], [0.09, 0.0, -0.383], atol=1e-12)


def test_key_points_are_differentiable():
    human = HumanModel.default()
    s = torch.from_numpy(state_layout.urdf_to_expmap(random_states(3, seed=2))).requires_grad_()
    human.torch_key_points(s).sum().backward()
    assert torch.isfinite(s.grad).all() and s.grad.abs().sum() > 0


def test_base_translation_moves_every_point():
    human = HumanModel.default()
    s = random_states(4, seed=3)
    moved = s.copy()
    moved[:, :3] += [1.0, -2.0, 0.5]
    np.testing.assert_allclose(human.key_points(moved) - human.key_points(s),
                               np.broadcast_to([1.0, -2.0, 0.5], (4, 9, 3)), atol=1e-12)


def test_bad_inputs_are_refused():
    human = HumanModel.default()
    with pytest.raises(ValueError, match='66'):
        human.key_points(np.zeros((3, 65)))
    with pytest.raises(ValueError, match='URDF'):
        HumanModel.from_urdf_string('<robot name="x"><link name="a"/></robot>')
    rotated = HumanModel.default().to_urdf().replace('rpy="0 0 0"', 'rpy="0 0 0.5"', 3)
    with pytest.raises(ValueError, match='rotated origin'):
        HumanModel.from_urdf_string(rotated)
    with pytest.raises(ValueError, match='offsets missing'):
        HumanModel({'pelvis': (0, 0, 1)})
