"""Arrays <-> nav_msgs/Path, with rclpy's and rosbags' message classes."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped as RclpyPoseStamped
from nav_msgs.msg import Path as RclpyPath
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import Marker as RclpyMarker
from visualization_msgs.msg import MarkerArray as RclpyMarkerArray

from msg_adapters.path import path_to_arrays, poses_to_path, sequence_element_class

STORE = get_typestore(Stores.ROS2_JAZZY)
PATH = 'nav_msgs/msg/Path'
T0 = 1_700_000_000_000_000_000
N = 7
STAMPS = T0 + np.arange(N, dtype=np.int64) * 100_000_000  # 10 Hz
POSITIONS = np.stack([np.linspace(0, 3, N), np.linspace(1, -1, N), np.full(N, 0.2)], axis=1)
YAWS = np.linspace(-3.0, 3.0, N)


@pytest.fixture(params=['rclpy', 'rosbags'])
def kind(request):
    return request.param


def path_cls(kind):
    return RclpyPath if kind == 'rclpy' else STORE.types[PATH]


def round_tripped(kind, msg):
    if kind == 'rosbags':
        return STORE.deserialize_cdr(STORE.serialize_cdr(msg, PATH), PATH)
    return msg


def test_round_trip(kind):
    msg = round_tripped(kind, poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world'))
    assert len(msg.poses) == N
    frame, stamps, positions, yaws = path_to_arrays(msg)
    assert frame == 'world'
    assert stamps.dtype == np.int64
    np.testing.assert_array_equal(stamps, STAMPS)
    np.testing.assert_array_equal(positions, POSITIONS)
    np.testing.assert_allclose(yaws, YAWS, atol=1e-12)


def test_message_fields(kind):
    msg = poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'map')
    assert msg.header.frame_id == 'map'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 0)
    last = msg.poses[-1]
    assert last.header.frame_id == 'map'
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == (1_700_000_000, 600_000_000)
    assert (last.pose.position.x, last.pose.position.y, last.pose.position.z) == (3.0, -1.0, 0.2)
    o = last.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], [0, 0, math.sin(1.5), math.cos(1.5)])


def test_header_stamp_can_differ_from_the_first_pose(kind):
    msg = round_tripped(kind, poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world',
                                            header_stamp_ns=T0 - 1))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_699_999_999, 999_999_999)
    assert msg.poses[0].header.stamp.nanosec == 0


def test_planar_positions_lie_on_the_ground(kind):
    msg = round_tripped(kind, poses_to_path(path_cls(kind), [5], [[1.0, 2.0]], [0.25], 'world'))
    frame, stamps, positions, yaws = path_to_arrays(msg)
    np.testing.assert_array_equal(positions, [[1.0, 2.0, 0.0]])
    assert stamps.tolist() == [5] and yaws[0] == pytest.approx(0.25)


def test_equal_stamps_are_allowed(kind):
    msg = poses_to_path(path_cls(kind), [3, 3, 4], np.zeros((3, 2)), np.zeros(3), 'world')
    assert path_to_arrays(msg)[1].tolist() == [3, 3, 4]


@pytest.mark.parametrize('stamps, positions, yaws, match', [
    ([], np.zeros((0, 3)), [], 'N >= 1'),
    ([1, 2], np.zeros((3, 3)), [0, 0], r'shape \(2, 3\) or \(2, 2\)'),
    ([1, 2], np.zeros((2, 4)), [0, 0], 'positions must have shape'),
    ([1, 2], np.zeros(6), [0, 0], 'positions must have shape'),
    ([1, 2], np.zeros((2, 3)), [0], r'yaws must have shape \(2,\)'),
    ([[1, 2]], np.zeros((2, 3)), [0, 0], r'stamps_ns must have shape \(N,\)'),
    ([1.0, 2.0], np.zeros((2, 3)), [0, 0], 'integer nanoseconds'),
    ([2, 1], np.zeros((2, 3)), [0, 0], r'non-decreasing: pose 1 \(1 ns\) is before pose 0'),
    ([1, 2], [[0, 0, 0], [0, math.nan, 0]], [0, 0], r'positions are not finite at poses \[1\]'),
    ([1, 2], np.zeros((2, 3)), [math.inf, 0], r'yaws are not finite at poses \[0\]'),
])
def test_writer_rejects_bad_arrays(kind, stamps, positions, yaws, match):
    with pytest.raises(ValueError, match=match):
        poses_to_path(path_cls(kind), stamps, positions, yaws, 'world')


def test_writer_rejects_empty_frame_and_bad_header_stamp(kind):
    with pytest.raises(ValueError, match='frame_id'):
        poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, '')
    with pytest.raises(ValueError, match='integer'):
        poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world', header_stamp_ns=0.5)


def test_empty_path_is_refused(kind):
    msg = poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world')
    msg.poses = []
    with pytest.raises(ValueError, match='empty Path'):
        path_to_arrays(msg)


def test_pose_in_another_frame_is_refused(kind):
    msg = poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world')
    msg.poses[3].header.frame_id = 'odom'
    with pytest.raises(ValueError, match="pose 3 is in frame 'odom', the path header in 'world'"):
        path_to_arrays(msg)


def test_pose_without_frame_is_in_the_header_frame(kind):
    msg = poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world')
    for pose in msg.poses:
        pose.header.frame_id = ''
    frame, _, positions, _ = path_to_arrays(round_tripped(kind, msg))
    assert frame == 'world'
    np.testing.assert_array_equal(positions, POSITIONS)


def test_non_finite_and_unusable_poses_are_refused(kind):
    msg = poses_to_path(path_cls(kind), STAMPS, POSITIONS, YAWS, 'world')
    msg.poses[2].pose.position.z = -math.inf
    with pytest.raises(ValueError, match='pose 2: position .* not finite'):
        path_to_arrays(msg)
    msg.poses[2].pose.position.z = 0.0
    o = msg.poses[5].pose.orientation
    o.x = o.y = o.z = o.w = 0.0
    with pytest.raises(ValueError, match='pose 5: orientation: .*norm'):
        path_to_arrays(msg)
    o.w = math.nan
    with pytest.raises(ValueError, match='pose 5: orientation: .*not finite'):
        path_to_arrays(msg)


def test_sequence_element_class():
    assert sequence_element_class(RclpyPath, 'poses') is RclpyPoseStamped
    assert sequence_element_class(RclpyMarkerArray, 'markers') is RclpyMarker
    assert sequence_element_class(STORE.types[PATH], 'poses').__msgtype__ == \
        'geometry_msgs/msg/PoseStamped'
    with pytest.raises(TypeError, match='not a sequence of messages'):
        sequence_element_class(RclpyPath, 'header')
    with pytest.raises(TypeError, match='not a sequence of messages'):
        sequence_element_class(STORE.types[PATH], 'header')
