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


@pytest.mark.parametrize('key_point', KEY_POINTS)
def test_a_limb_moves_its_key_point_and_no_other_limb(key_point):
    """limb_of(k): each rotation of it moves k, and none moves a key point on
    another branch (the other arm, the legs, the base origin)."""
    from hmp_ros.skeleton import JOINT_NAMES, limb_of, rotation_slice

    human = HumanModel.default()
    s = random_states(1, seed=5)
    k = KEY_POINTS.index(key_point)
    before = human.key_points(s)[0]
    limb = limb_of(key_point)
    assert (key_point == 'pelvis') == (limb == ())
    assert 'torso' not in limb and 'pelvis' not in limb
    for joint in limb:
        moved = s.copy()
        moved[0, rotation_slice(JOINT_NAMES.index(joint) + 1)] += 0.3
        shift = np.linalg.norm(human.key_points(moved)[0] - before, axis=-1)
        assert shift[k] > 1e-3, joint
        # Key points moved by this rotation: the chain below it only.
        assert shift[KEY_POINTS.index('pelvis')] < 1e-12
        assert all(shift[i] < 1e-12 for i, name in enumerate(KEY_POINTS)
                   if joint not in _ancestors(name))


def _ancestors(key_point):
    from hmp_ros.skeleton import JOINT_PARENT

    found, joint = [], JOINT_PARENT.get(key_point)
    while joint is not None:
        found.append(joint)
        joint = JOINT_PARENT[joint]
    return found


def test_level_by_level_kinematics_is_the_chain_joint_by_joint_with_its_gradient():
    # The FK runs one product per level of the tree; a plain walk down the chain,
    # joint by joint, must give the same positions and the same gradient, also with
    # per-subject offsets broadcast over time.
    from hmp_ros.kinematics import _PARENT_INDEX, forward_kinematics

    def chain(states, offsets):
        base, rot = state_layout.rotation_matrices(states, 'expmap')
        frames, positions = [rot[..., 0, :, :]], [base]
        for i, parent in enumerate(_PARENT_INDEX):
            positions.append(positions[parent] + (frames[parent] @ offsets[..., i, :, None])[..., 0])
            frames.append(frames[parent] @ rot[..., i + 1, :, :])
        return torch.stack(positions, dim=-2)

    gen = torch.Generator().manual_seed(3)
    offsets = torch.as_tensor(HumanModel.default().offset_array)
    per_subject = offsets * (1 + 0.1 * torch.rand(2, 1, 20, 1, generator=gen, dtype=torch.float64))
    for off in (offsets, per_subject):
        states = torch.randn(2, 5, 66, generator=gen, dtype=torch.float64, requires_grad=True)
        weights = torch.randn(2, 5, 21, 3, generator=gen, dtype=torch.float64)
        ours = forward_kinematics(states, off)
        (grad_ours,) = torch.autograd.grad((ours * weights).sum(), states)
        theirs = chain(states, off)
        (grad_theirs,) = torch.autograd.grad((theirs * weights).sum(), states)
        torch.testing.assert_close(ours, theirs, rtol=0, atol=1e-12)
        torch.testing.assert_close(grad_ours, grad_theirs, rtol=0, atol=1e-11)
