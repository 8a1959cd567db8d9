"""Robot model: Pinocchio frames and Jacobians against finite differences, the
torch bridge, and FCL collision of the robot bodies."""

import math

import numpy as np
import pytest
import torch

from hmp_ros.resources import config_path
from hmp_ros.robot import RobotModel
from hmp_ros.scene import Box, Cylinder, Scene, Sphere

torch.set_num_threads(1)


@pytest.fixture(scope='module')
def base():
    return RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['base_footprint', 'body'])


@pytest.fixture(scope='module')
def arm():
    return RobotModel.from_urdf(config_path('robot_arm.urdf'), ['ee', 'forearm'])


def finite_difference_jacobian(robot, q, eps=1e-6):
    cols = []
    for i in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[i] = eps
        cols.append((robot.positions(q + dq) - robot.positions(q - dq)) / (2 * eps))
    return np.stack(cols, axis=-1)  # (k, 3, nq)


def test_mobile_base_kinematics(base):
    assert base.nq == 3 and base.joint_names == ['base_x', 'base_y', 'base_yaw']
    pos = base.positions([1.0, -2.0, 0.7])
    np.testing.assert_allclose(pos, [[1.0, -2.0, 0.0], [1.0, -2.0, 0.6]], atol=1e-12)
    assert base.frame_radius('body') == pytest.approx(0.3)
    assert base.frame_radius('base_footprint') == 0.0


@pytest.mark.parametrize('name', ['base', 'arm'])
def test_jacobians_match_finite_differences(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, robot.nq)
        pos, jac = robot.positions_and_jacobians(q)
        np.testing.assert_allclose(pos, robot.positions(q), atol=1e-12)
        np.testing.assert_allclose(jac, finite_difference_jacobian(robot, q), atol=1e-7)


def test_jacobian_equals_pinocchio_compute_frame_jacobian(arm):
    import pinocchio as pin
    q = np.array([0.3, -0.4, 1.1, 0.2])
    _, jac = arm.positions_and_jacobians(q)
    data = arm.model.createData()
    for i, fid in enumerate(arm.frame_ids):
        ref = pin.computeFrameJacobian(arm.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(jac[i], ref[:3], atol=1e-12)


@pytest.mark.parametrize('name', ['base', 'arm'])
def test_autograd_bridge_gradcheck(name, request):
    robot = request.getfixturevalue(name)
    x = torch.tensor(np.random.default_rng(1).uniform(-1, 1, (6, robot.nq)), requires_grad=True)
    assert torch.autograd.gradcheck(robot.frame_positions, (x,), eps=1e-6, atol=1e-6)
    assert robot.frame_positions(x).shape == (6, 2, 3)


def test_bridge_gives_exact_gradient_of_a_cost(arm):
    # d/dq of ||p_ee - target||^2 = 2 J^T (p - target), with J from Pinocchio
    q = np.array([0.1, 0.5, -0.7, 0.3])
    target = np.array([0.2, 0.1, 0.6])
    x = torch.tensor(q, requires_grad=True)
    ((arm.frame_positions(x)[0] - torch.tensor(target)) ** 2).sum().backward()
    pos, jac = arm.positions_and_jacobians(q)
    np.testing.assert_allclose(x.grad.numpy(), 2 * jac[0].T @ (pos[0] - target), atol=1e-12)


def test_inverse_kinematics(arm, base):
    q = arm.inverse_kinematics('ee', [0.3, 0.1, 0.5], q0=[0, 0.3, 0.3, 0.3])
    np.testing.assert_allclose(arm.positions(q)[0], [0.3, 0.1, 0.5], atol=1e-5)
    assert np.all(q >= arm.lower_limits) and np.all(q <= arm.upper_limits)
    q = base.inverse_kinematics('body', [2.0, -1.0], q0=[0, 0, 0.5])  # x-y only
    np.testing.assert_allclose(q, [2.0, -1.0, 0.5], atol=1e-6)


def test_base_body_is_a_cylinder_at_the_base_frame(base):
    bodies = base.collision_primitives([1.0, 2.0, 0.3])
    assert len(bodies) == 1 and isinstance(bodies[0], Cylinder)
    np.testing.assert_allclose(bodies[0].center, [1.0, 2.0, 0.6], atol=1e-12)
    assert bodies[0].radius == pytest.approx(0.3) and bodies[0].length == pytest.approx(1.2)


def test_base_scene_distance_with_fcl(base):
    scene = Scene([Sphere([3.0, 0.0, 0.6], 0.5, name='ball'), Box([0, 5, 0.5], [1, 1, 1], name='crate')])
    info = base.scene_distance([1.0, 0.0, 0.0], scene)
    assert info.obstacle == 'ball' and info.distance == pytest.approx(3.0 - 1.0 - 0.3 - 0.5, abs=1e-6)
    clearance = base.trajectory_clearance([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.5, 0.0, 0.0]], scene)
    assert clearance[0] == pytest.approx(1.2, abs=1e-6) and clearance[1] == pytest.approx(0.2, abs=1e-6)
    assert clearance[2] < 0  # the body overlaps the ball


def test_arm_collision_bodies_follow_the_links(arm):
    q = np.zeros(4)
    bodies = {b.name: b for b in arm.collision_primitives(q)}
    assert set(bodies) == {'base_link_collision_0', 'upper_arm_collision_0', 'forearm_collision_0',
                           'hand_collision_0'}
    # straight up: the upper arm cylinder is centred 0.25 + 0.15 m above the base
    np.testing.assert_allclose(bodies['upper_arm_collision_0'].center, [0, 0, 0.4], atol=1e-12)
    q = np.array([0.0, math.pi / 2, 0.0, 0.0])  # shoulder pitched forward: arm along +x
    bodies = {b.name: b for b in arm.collision_primitives(q)}
    np.testing.assert_allclose(bodies['upper_arm_collision_0'].center, [0.15, 0, 0.25], atol=1e-12)


def test_default_frames_and_configuration_at():
    base = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'))
    assert base.frames == ('body',)
    np.testing.assert_allclose(base.configuration_at([1.5, -0.5]), [1.5, -0.5, 0.0], atol=1e-9)
    arm = RobotModel.from_urdf(config_path('robot_arm.urdf').read_text().replace(
        '<collision>', '<!--').replace('</collision>', '-->'))
    assert arm.frames == ('ee',) and not arm.collision_bodies


def test_errors(tmp_path):
    path = config_path('robot_mobile_base.urdf')
    with pytest.raises(ValueError, match=r"no frames \['hand'\]"):
        RobotModel.from_urdf(path, ['hand'])
    with pytest.raises(ValueError, match='at least one frame'):
        RobotModel.from_urdf(path, [])
    with pytest.raises(FileNotFoundError):
        RobotModel.from_urdf(tmp_path / 'missing.urdf', ['body'])
    continuous = path.read_text().replace('type="revolute"', 'type="continuous"')
    with pytest.raises(ValueError, match='nq=4 != nv=3'):
        RobotModel.from_urdf(continuous, ['body'])
    robot = RobotModel.from_urdf(path, ['body'])
    with pytest.raises(ValueError, match='nq=3'):
        robot.positions([0.0, 0.0])
    with pytest.raises(ValueError, match='not finite'):
        robot.positions([0.0, float('nan'), 0.0])
