"""Batched chain kinematics against Pinocchio's own pass, one configuration at a time."""

import numpy as np
import pytest

from hmp_ros.resources import config_path
from hmp_ros.robot import RobotModel
from hmp_ros.robot.chain import MAX_MOVING_JOINTS, from_model


def _link(name):
    return f'<link name="{name}"/>'


def _joint(name, kind, parent, child, xyz, rpy, axis):
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>' if kind != 'fixed' else ''
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}</joint>')


def _urdf(joints):
    links = {'root'} | {j[3] for j in joints}
    return ('<robot name="test">' + ''.join(_link(n) for n in sorted(links))
            + ''.join(_joint(*j) for j in joints) + '</robot>')


# A tree with rotated and offset origins, a prismatic joint along y, a fixed
# joint and two branches; every axis is a coordinate axis.
TREE = _urdf([
    ('slide', 'prismatic', 'root', 'carriage', '0.1 -0.2 0.3', '0.3 0 0', '0 1 0'),
    ('turn', 'revolute', 'carriage', 'column', '0 0 0.4', '0 0.2 -0.5', '0 0 1'),
    ('elbow', 'revolute', 'column', 'forearm', '0.3 0.1 0', '0.1 0.2 0.3', '1 0 0'),
    ('tool_mount', 'fixed', 'forearm', 'tool', '0.25 0 0.05', '0 0.7 0', '1 0 0'),
    ('side', 'revolute', 'carriage', 'side_arm', '-0.2 0 0.1', '0 0 1.2', '0 1 0'),
])


def _random_q(robot, shape, seed=0):
    return np.random.default_rng(seed).uniform(-2.0, 2.0, shape + (robot.nq,))


@pytest.mark.parametrize('urdf, frames', [
    (config_path('robot_mobile_base.urdf'), ['base_footprint', 'body']),
    (config_path('robot_arm.urdf'), ['ee', 'forearm', 'hand']),
    (TREE, ['tool', 'side_arm', 'column', 'root']),
])
def test_batched_kinematics_equal_pinocchio(urdf, frames):
    robot = RobotModel.from_urdf(urdf, frames)
    assert robot._chain is not None
    q = _random_q(robot, (4, 7))
    pos, jac = robot.positions_and_jacobians(q)
    ref_pos, ref_jac = robot.pinocchio_positions_and_jacobians(q)
    assert pos.shape == (4, 7, len(frames), 3) and jac.shape == (4, 7, len(frames), 3, robot.nq)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-12)
    np.testing.assert_allclose(jac, ref_jac, atol=1e-12)
    np.testing.assert_allclose(robot.positions(q), ref_pos, atol=1e-12)
    # one configuration, without a batch axis
    single, _ = robot.positions_and_jacobians(q[1, 2])
    np.testing.assert_allclose(single, ref_pos[1, 2], atol=1e-12)


def test_a_frame_moves_only_with_its_own_joints():
    robot = RobotModel.from_urdf(TREE, ['side_arm', 'tool'])
    _, jac = robot.positions_and_jacobians(_random_q(robot, (3,)))
    names = robot.joint_names
    # the side arm hangs off the carriage: the turn and elbow joints do not move it
    for joint in ('turn', 'elbow'):
        assert np.all(jac[:, 0, :, names.index(joint)] == 0)
    assert np.any(jac[:, 1, :, names.index('elbow')] != 0)


def test_other_joints_keep_pinocchios_loop():
    # An axis off the coordinate axes loads as a RevoluteUnaligned joint.
    tilted = TREE.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0.6 0.8"/>')
    robot = RobotModel.from_urdf(tilted, ['tool'])
    assert robot._chain is None
    q = _random_q(robot, (5,))
    pos, jac = robot.positions_and_jacobians(q)
    ref_pos, ref_jac = robot.pinocchio_positions_and_jacobians(q)
    np.testing.assert_array_equal(pos, ref_pos)
    np.testing.assert_array_equal(jac, ref_jac)


def test_long_chains_keep_pinocchios_loop():
    # The human model: more than MAX_MOVING_JOINTS joints move a toe and a wrist.
    human = RobotModel.from_urdf(config_path('human.urdf'), ['lWrist', 'rToe'])
    assert human._chain is None
    wrist = [human.model.getFrameId('lWrist')]
    assert from_model(human.model, wrist) is None
    chain = from_model(human.model, wrist, most=None)
    assert chain.moving_joints > MAX_MOVING_JOINTS
    # still right when asked for: the limit is about speed
    q = _random_q(human, (3,))
    pos, jac = chain.positions_and_jacobians(q)
    ref_pos, ref_jac = human.pinocchio_positions_and_jacobians(q)
    np.testing.assert_allclose(pos[:, 0], ref_pos[:, 0], atol=1e-12)
    np.testing.assert_allclose(jac[:, 0], ref_jac[:, 0], atol=1e-12)


def test_bad_configurations_are_refused_before_the_kinematics():
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    with pytest.raises(ValueError, match='not finite'):
        robot.positions_and_jacobians([[0.0, np.nan, 0.0]])
    with pytest.raises(ValueError, match='nq=3'):
        robot.positions(np.zeros((2, 4)))
