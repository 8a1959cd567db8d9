"""Robot poses <-> Odometry / PoseStamped, with rclpy's and rosbags' message classes."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped as RclpyPoseStamped
from nav_msgs.msg import Odometry as RclpyOdometry
from rosbags.typesys import Stores, get_typestore

from msg_adapters.robot import (FrameMismatchError, StampedPose, odometry_to_pose,
                                pose_stamped_to_pose, pose_to_odometry, pose_to_pose_stamped,
                                quaternion_to_yaw, yaw_to_quaternion)

STORE = get_typestore(Stores.ROS2_JAZZY)
ODOMETRY = 'nav_msgs/msg/Odometry'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
POSE = StampedPose(1_700_000_000_123_456_789, 'world', np.array([1.5, -2.0, 0.1]), 2.5)


def rotate(quat, vector):
    """``vector`` rotated by the unit quaternion (x, y, z, w)."""
    x, y, z, w = quat
    u = np.array([x, y, z])
    v = np.asarray(vector, dtype=float)
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def round_tripped(kind, name, msg):
    """rosbags messages go through CDR, proving they are well formed."""
    if kind == 'rosbags':
        return STORE.deserialize_cdr(STORE.serialize_cdr(msg, name), name)
    return msg


@pytest.fixture(params=['rclpy', 'rosbags'])
def kind(request):
    return request.param


def odometry_cls(kind):
    return RclpyOdometry if kind == 'rclpy' else STORE.types[ODOMETRY]


def pose_stamped_cls(kind):
    return RclpyPoseStamped if kind == 'rclpy' else STORE.types[POSE_STAMPED]


# ------------------------------------------------------------- quaternions
def test_yaw_to_quaternion_quarter_turn_rotates_x_onto_y():
    quat = yaw_to_quaternion(math.pi / 2)
    np.testing.assert_allclose(quat, [0, 0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(rotate(quat, [1, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rotate(quat, [0, 1, 0]), [-1, 0, 0], atol=1e-15)


@pytest.mark.parametrize('yaw', [0.0, 0.3, -1.2, math.pi / 2, 3.0, -3.0])
def test_yaw_round_trip(yaw):
    assert quaternion_to_yaw(*yaw_to_quaternion(yaw)) == pytest.approx(yaw, abs=1e-12)


def test_yaw_is_wrapped_into_minus_pi_pi():
    assert quaternion_to_yaw(*yaw_to_quaternion(2 * math.pi + 0.25)) == pytest.approx(0.25)
    assert quaternion_to_yaw(*yaw_to_quaternion(-math.pi - 0.25)) == pytest.approx(math.pi - 0.25)


def test_quaternion_is_normalised_and_sign_does_not_matter():
    x, y, z, w = yaw_to_quaternion(0.7)
    assert quaternion_to_yaw(3 * x, 3 * y, 3 * z, 3 * w) == pytest.approx(0.7)
    assert quaternion_to_yaw(-x, -y, -z, -w) == pytest.approx(0.7)


def test_yaw_of_a_tilted_quaternion_is_the_heading_of_its_x_axis():
    # pitch 0.4 about y after yaw 1.0 about z: x axis still heads at 1.0 rad
    cy, sy, cp, sp = math.cos(0.5), math.sin(0.5), math.cos(0.2), math.sin(0.2)
    quat = (-sy * sp, cy * sp, sy * cp, cy * cp)  # q_z(1.0) * q_y(0.4)
    heading = rotate(quat, [1, 0, 0])
    assert math.atan2(heading[1], heading[0]) == pytest.approx(1.0)
    assert quaternion_to_yaw(*quat) == pytest.approx(1.0)


@pytest.mark.parametrize('quat', [(0, 0, 0, 0), (1e-9, 0, 0, 1e-9)])
def test_zero_quaternion_is_not_a_rotation(quat):
    with pytest.raises(ValueError, match='norm'):
        quaternion_to_yaw(*quat)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_quaternion_and_yaw(bad):
    with pytest.raises(ValueError, match='not finite'):
        quaternion_to_yaw(0, 0, bad, 1)
    with pytest.raises(ValueError, match='finite'):
        yaw_to_quaternion(bad)


# ------------------------------------------------------------- StampedPose
def test_stamped_pose_validates_and_is_immutable():
    pose = StampedPose(3, 'world', [1, 2, 3], 0.5)
    assert pose.position.dtype == np.float64 and pose.position.shape == (3,)
    with pytest.raises(ValueError):
        pose.position[0] = 7.0
    assert pose == StampedPose(3, 'world', np.array([1.0, 2.0, 3.0]), 0.5)
    assert pose != StampedPose(3, 'world', [1, 2, 3.5], 0.5)
    assert len({pose, StampedPose(3, 'world', [1, 2, 3], 0.5)}) == 1
    with pytest.raises(ValueError, match='shape'):
        StampedPose(3, 'world', [1, 2], 0.5)
    with pytest.raises(ValueError, match='finite'):
        StampedPose(3, 'world', [1, math.nan, 2], 0.5)
    with pytest.raises(ValueError, match='yaw'):
        StampedPose(3, 'world', [1, 2, 3], math.inf)
    with pytest.raises(ValueError, match='integer'):
        StampedPose(1.5, 'world', [1, 2, 3], 0.0)


# ---------------------------------------------------------------- Odometry
def test_odometry_round_trip(kind):
    msg = pose_to_odometry(odometry_cls(kind), POSE, child_frame_id='base_link',
                           linear_velocity=(0.4, 0.0, 0.0), angular_z=-0.3)
    msg = round_tripped(kind, ODOMETRY, msg)
    assert msg.header.stamp.sec == 1_700_000_000 and msg.header.stamp.nanosec == 123_456_789
    assert msg.header.frame_id == 'world' and msg.child_frame_id == 'base_link'
    assert msg.twist.twist.linear.x == 0.4 and msg.twist.twist.angular.z == -0.3
    assert list(msg.pose.covariance) == [0.0] * 36
    back = odometry_to_pose(msg, 'world')
    assert back.stamp_ns == POSE.stamp_ns and back.frame_id == 'world'
    np.testing.assert_array_equal(back.position, POSE.position)
    assert back.yaw == pytest.approx(POSE.yaw, abs=1e-12)


def test_odometry_known_values(kind):
    msg = pose_to_odometry(odometry_cls(kind), StampedPose(7, 'map', [1, 2, 0], math.pi / 2))
    o = msg.pose.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], [0, 0, math.sqrt(0.5), math.sqrt(0.5)])
    assert msg.child_frame_id == 'base_footprint'
    assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.0, 0.0)


def test_odometry_in_another_frame_is_refused(kind):
    msg = pose_to_odometry(odometry_cls(kind), StampedPose(9, 'odom', [0, 0, 0], 0.0))
    with pytest.raises(FrameMismatchError, match="'odom', expected the fixed frame 'world'") as err:
        odometry_to_pose(msg, 'world')
    assert (err.value.given, err.value.expected) == ('odom', 'world')
    assert isinstance(err.value, ValueError)


def test_odometry_with_empty_frame_is_a_mismatch(kind):
    msg = pose_to_odometry(odometry_cls(kind), POSE)
    msg.header.frame_id = ''
    with pytest.raises(FrameMismatchError,
                       match="empty frame_id, expected the fixed frame 'world'"):
        odometry_to_pose(msg, 'world')


def test_odometry_with_zero_stamp_is_refused(kind):
    msg = pose_to_odometry(odometry_cls(kind), StampedPose(0, 'world', [0, 0, 0], 0.0))
    with pytest.raises(ValueError, match='zero stamp'):
        odometry_to_pose(msg, 'world')


@pytest.mark.parametrize('field', ['x', 'y', 'z'])
def test_odometry_with_non_finite_position_is_refused(kind, field):
    msg = pose_to_odometry(odometry_cls(kind), POSE)
    setattr(msg.pose.pose.position, field, math.nan)
    with pytest.raises(ValueError, match='position .* not finite'):
        odometry_to_pose(msg, 'world')


def test_odometry_with_default_orientation_is_refused(kind):
    msg = pose_to_odometry(odometry_cls(kind), POSE)
    o = msg.pose.pose.orientation
    o.x = o.y = o.z = o.w = 0.0
    with pytest.raises(ValueError, match='Odometry: orientation: .*norm'):
        odometry_to_pose(msg, 'world')
    o.w = math.inf
    with pytest.raises(ValueError, match='Odometry: orientation: .*not finite'):
        odometry_to_pose(msg, 'world')


def test_odometry_writer_rejects_bad_twist_and_frames():
    with pytest.raises(ValueError, match='linear_velocity'):
        pose_to_odometry(RclpyOdometry, POSE, linear_velocity=(1.0, 0.0))
    with pytest.raises(ValueError, match='linear_velocity'):
        pose_to_odometry(RclpyOdometry, POSE, linear_velocity=(math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match='angular_z'):
        pose_to_odometry(RclpyOdometry, POSE, angular_z=math.inf)
    with pytest.raises(ValueError, match='child_frame_id'):
        pose_to_odometry(RclpyOdometry, POSE, child_frame_id='')
    with pytest.raises(ValueError, match='empty frame_id'):
        pose_to_odometry(RclpyOdometry, StampedPose(1, '', [0, 0, 0], 0.0))
    with pytest.raises(ValueError, match='fixed_frame'):
        odometry_to_pose(pose_to_odometry(RclpyOdometry, POSE), '')


# ------------------------------------------------------------- PoseStamped
def test_pose_stamped_round_trip(kind):
    msg = round_tripped(kind, POSE_STAMPED, pose_to_pose_stamped(pose_stamped_cls(kind), POSE))
    assert msg.header.frame_id == 'world'
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (1.5, -2.0, 0.1)
    back = pose_stamped_to_pose(msg, 'world')
    assert back.stamp_ns == POSE.stamp_ns
    np.testing.assert_array_equal(back.position, POSE.position)
    assert back.yaw == pytest.approx(POSE.yaw, abs=1e-12)


def test_goal_pose_with_zero_stamp_is_accepted(kind):
    msg = round_tripped(kind, POSE_STAMPED, pose_to_pose_stamped(
        pose_stamped_cls(kind), StampedPose(0, 'world', [3, 4, 0], -math.pi / 2)))
    goal = pose_stamped_to_pose(msg, 'world')
    assert goal.stamp_ns == 0 and goal.yaw == pytest.approx(-math.pi / 2)


def test_pose_stamped_checks(kind):
    msg = pose_to_pose_stamped(pose_stamped_cls(kind), POSE)
    with pytest.raises(FrameMismatchError, match="PoseStamped is in frame 'world', expected the "
                                                 "fixed frame 'map'"):
        pose_stamped_to_pose(msg, 'map')
    msg.header.frame_id = ''
    with pytest.raises(FrameMismatchError, match='empty frame_id'):
        pose_stamped_to_pose(msg, 'world')
    msg.header.frame_id = 'world'
    msg.pose.position.y = math.inf
    with pytest.raises(ValueError, match='not finite'):
        pose_stamped_to_pose(msg, 'world')
    msg.pose.position.y = 0.0
    msg.pose.orientation.x = msg.pose.orientation.y = 0.0
    msg.pose.orientation.z = msg.pose.orientation.w = 0.0
    with pytest.raises(ValueError, match='norm'):
        pose_stamped_to_pose(msg, 'world')


def test_default_rclpy_pose_stamped_is_refused():
    msg = RclpyPoseStamped()
    msg.header.frame_id = 'world'
    msg.pose.orientation.w = 0.0  # rclpy defaults w to 1; a hand-made all-zero quaternion
    with pytest.raises(ValueError, match='norm'):
        pose_stamped_to_pose(msg, 'world')
    msg.pose.orientation.w = 1.0
    assert pose_stamped_to_pose(msg, 'world').yaw == 0.0


@pytest.mark.parametrize('axis', ['x', 'y', 'z'])
def test_a_pose_beyond_the_physical_limit_is_refused(kind, axis):
    msg = pose_to_odometry(odometry_cls(kind), POSE)
    setattr(msg.pose.pose.position, axis, 1e30)
    with pytest.raises(ValueError, match='Odometry: position .* beyond the physical limit'):
        odometry_to_pose(msg, 'world')
    goal = pose_to_pose_stamped(pose_stamped_cls(kind), POSE)
    setattr(goal.pose.position, axis, -1000.5)
    with pytest.raises(ValueError, match='PoseStamped: position .* beyond the physical limit'):
        pose_stamped_to_pose(goal, 'world')


@pytest.mark.parametrize('scale', [0.5, 1.2, 3.0])
def test_a_quaternion_that_is_not_unit_is_refused(kind, scale):
    msg = pose_to_pose_stamped(pose_stamped_cls(kind), POSE)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (scale * v for v in yaw_to_quaternion(0.4))
    with pytest.raises(ValueError, match='orientation: .*not a unit quaternion'):
        pose_stamped_to_pose(msg, 'world')


def test_a_quaternion_off_by_rounding_is_accepted(kind):
    msg = pose_to_odometry(odometry_cls(kind), POSE)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = (1.004 * v for v in yaw_to_quaternion(0.4))   # float32 and worse
    assert odometry_to_pose(msg, 'world').yaw == pytest.approx(0.4)


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_a_non_finite_orientation_is_refused(kind, bad):
    msg = pose_to_odometry(odometry_cls(kind), POSE)
    msg.pose.pose.orientation.z = bad
    with pytest.raises(ValueError, match='orientation: .*not finite'):
        odometry_to_pose(msg, 'world')
