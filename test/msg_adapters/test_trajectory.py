"""JointTrajectory <-> predicted states, with rclpy's and rosbags' message classes."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from trajectory_msgs.msg import JointTrajectory as RclpyJointTrajectory
from trajectory_msgs.msg import JointTrajectoryPoint

from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from msg_adapters.trajectory import (arrays_to_joint_trajectory, duration_to_ns,
                                     joint_trajectory_to_arrays, ns_to_duration_fields)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS_TRAJECTORY = TYPESTORE.types['trajectory_msgs/msg/JointTrajectory']
MSG_CLASSES = pytest.mark.parametrize(
    'msg_cls', [RclpyJointTrajectory, ROSBAGS_TRAJECTORY], ids=['rclpy', 'rosbags'])
FRAME_NS = 33_333_333


def _states(t: int = 5) -> np.ndarray:
    return np.sin(np.arange(t * STATE_DIM).reshape(t, STATE_DIM) * 0.37)


def _times(t: int = 5) -> np.ndarray:
    return np.arange(1, t + 1, dtype=np.int64) * FRAME_NS


@MSG_CLASSES
def test_round_trip(msg_cls):
    states = _states()
    msg = arrays_to_joint_trajectory(msg_cls, 12_000_000_007, _times(), states)
    assert msg.header.frame_id == 'world' and list(msg.joint_names) == list(STATE_NAMES)
    assert msg.points[1].time_from_start.sec == 0
    assert msg.points[1].time_from_start.nanosec == 2 * FRAME_NS
    stamp, times, positions = joint_trajectory_to_arrays(msg)
    assert stamp == 12_000_000_007
    np.testing.assert_array_equal(times, _times())
    np.testing.assert_array_equal(positions, states)


def test_rosbags_message_survives_cdr_serialisation():
    msg = arrays_to_joint_trajectory(ROSBAGS_TRAJECTORY, 3, _times(2), _states(2))
    name = 'trajectory_msgs/msg/JointTrajectory'
    back = TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, name), name)
    stamp, times, positions = joint_trajectory_to_arrays(back)
    assert stamp == 3
    np.testing.assert_array_equal(positions, _states(2))


def test_joints_in_another_order_are_reordered():
    states = _states(3)
    order = np.random.default_rng(0).permutation(STATE_DIM)
    msg = arrays_to_joint_trajectory(RclpyJointTrajectory, 1, _times(3), states[:, order],
                                     names=[STATE_NAMES[i] for i in order])
    _, _, positions = joint_trajectory_to_arrays(msg)
    np.testing.assert_array_equal(positions, states)


def _msg(**change):
    msg = arrays_to_joint_trajectory(RclpyJointTrajectory, 1, _times(3), _states(3))
    for key, value in change.items():
        setattr(msg, key, value)
    return msg


def test_validation_errors():
    with pytest.raises(ValueError, match='no points'):
        joint_trajectory_to_arrays(_msg(points=[]))
    with pytest.raises(ValueError, match="missing 1: 'baseTransX'"):
        joint_trajectory_to_arrays(_msg(joint_names=['other'] + list(STATE_NAMES[1:])))
    with pytest.raises(ValueError, match='duplicate'):
        joint_trajectory_to_arrays(_msg(joint_names=[STATE_NAMES[1]] + list(STATE_NAMES[1:])))
    msg = _msg()
    msg.points[1].positions = [0.0] * 3
    with pytest.raises(ValueError, match='point 1 has 3 positions for 66'):
        joint_trajectory_to_arrays(msg)
    msg = _msg()
    values = list(msg.points[2].positions)
    values[4] = float('nan')
    msg.points[2].positions = values
    with pytest.raises(ValueError, match=f"point 2 has non-finite positions for '{STATE_NAMES[4]}'"):
        joint_trajectory_to_arrays(msg)
    msg = _msg()
    msg.points[2].time_from_start = msg.points[1].time_from_start
    with pytest.raises(ValueError, match='must increase: point 2'):
        joint_trajectory_to_arrays(msg)
    point = JointTrajectoryPoint(positions=[0.0] * STATE_DIM)
    point.time_from_start.sec = -1
    with pytest.raises(ValueError, match='negative'):
        joint_trajectory_to_arrays(_msg(points=[point]))
    with pytest.raises(ValueError, match='must be 3 integers'):
        arrays_to_joint_trajectory(RclpyJointTrajectory, 1, _times(2), _states(3))
    with pytest.raises(ValueError, match=r'shape \(T >= 1, 66\)'):
        arrays_to_joint_trajectory(RclpyJointTrajectory, 1, _times(2), _states(2)[:, :5])


def test_durations():
    assert duration_to_ns(type('D', (), {'sec': 2, 'nanosec': 5})) == 2_000_000_005
    assert ns_to_duration_fields(-1) == {'sec': -1, 'nanosec': 999_999_999}
    with pytest.raises(ValueError):
        duration_to_ns(type('D', (), {'sec': 0, 'nanosec': 10**9}))
