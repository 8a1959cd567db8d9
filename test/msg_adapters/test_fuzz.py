"""Property-based fuzzing of the message adapters (hypothesis).

Every generated message is built with the real message classes (rclpy's and
the rosbags typestore's) around states of a shipped walk. The properties:
an adapter raises nothing but ``ValueError``; what it accepts is finite and
within the documented limits of :mod:`hmp_ros.limits`; it accepts exactly
what an independent reading of the message's rules accepts, with the same
values; the order of the names does not matter.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped as RclpyPoseStamped
from hypothesis import HealthCheck, given, settings
from hypothesis.configuration import set_hypothesis_home_dir
from hypothesis import strategies as st
from nav_msgs.msg import Odometry as RclpyOdometry
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState as RclpyJointState

from hmp_ros import limits
from hmp_ros.bag_io import read_human_bag
from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from msg_adapters.joint_state import joint_state_to_array
from msg_adapters.robot import FrameMismatchError, odometry_to_pose, pose_stamped_to_pose
from shared_data import REPO_ROOT

STORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS_JOINT_STATE = STORE.types['sensor_msgs/msg/JointState']
ROSBAGS_ODOMETRY = STORE.types['nav_msgs/msg/Odometry']
ROSBAGS_POSE_STAMPED = STORE.types['geometry_msgs/msg/PoseStamped']
CLIP = REPO_ROOT / 'bags' / 'dataset-2_walk_normal_006.mcap'

NAMES = list(STATE_NAMES)
# The documented limits, spelled out again from the names (not read back from
# the code under test): base translation 1e3 m, joint angles 2 pi.
BOUND = np.array([1e3 if n.startswith('baseTrans') else 2 * math.pi for n in NAMES])
UNKNOWN = ['tailRotX', 'baseTransW', 'lWristRotx', '', ' baseTransX', 'rToeRotZ\x00', 'x']
INT32 = st.integers(-(2**31), 2**31 - 1)
UINT32 = st.integers(0, 2**32 - 1)
# Examples of the main test; the others run a fraction of it.
MAX_EXAMPLES = int(os.environ.get('HMP_FUZZ_EXAMPLES', 20_000))


# Hypothesis keeps caches under its home directory (./.hypothesis by default):
# not in the checkout. No example database either.
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / 'hmp_ros-hypothesis')


def fuzz(examples: int):
    return settings(max_examples=examples, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope='module')
def clip_states() -> np.ndarray:
    return read_human_bag(CLIP).states


# Values that break or straddle a limit, and ordinary finite ones.
EDGE = st.sampled_from([
    math.nan, -math.nan, math.inf, -math.inf, 1e30, -1e30, 1e308, -1e308, 5e-324, -0.0,
    1e3, -1e3, math.nextafter(1e3, math.inf), math.nextafter(-1e3, -math.inf),
    2 * math.pi, -2 * math.pi, math.nextafter(2 * math.pi, math.inf),
    math.nextafter(-2 * math.pi, -math.inf), 7.0, -7.0, 999.0, 1001.0])
VALUE = st.one_of(EDGE, st.floats(allow_nan=True, allow_infinity=True),
                  st.floats(-10.0, 10.0), st.floats(-2e3, 2e3))


KINDS = ['ordered', 'permuted', 'dropped', 'duplicate', 'unknown', 'extra', 'empty', 'few']
CLASSES = [RclpyJointState, ROSBAGS_JOINT_STATE]


def _names(kind: str, rng: np.random.Generator) -> list:
    """The expected names reordered, one dropped, duplicated, replaced or
    added, none, or a few names (known or not)."""
    names = list(NAMES)
    if kind != 'ordered':
        names = [names[i] for i in rng.permutation(STATE_DIM)]
    if kind == 'dropped':
        del names[rng.integers(STATE_DIM)]
    elif kind == 'duplicate':
        names[rng.integers(STATE_DIM)] = names[rng.integers(STATE_DIM)]
    elif kind == 'unknown':
        names[rng.integers(STATE_DIM)] = UNKNOWN[rng.integers(len(UNKNOWN))]
    elif kind == 'extra':
        names.insert(rng.integers(STATE_DIM + 1), (UNKNOWN + NAMES)[rng.integers(len(UNKNOWN) + STATE_DIM)])
    elif kind == 'empty':
        names = []
    elif kind == 'few':
        names = [(NAMES + UNKNOWN)[i] for i in rng.integers(0, STATE_DIM + len(UNKNOWN), rng.integers(5))]
    return names


def _build(msg_cls, names, positions, stamp, frame_id='world'):
    sec, nanosec = stamp
    if msg_cls is RclpyJointState:
        msg = RclpyJointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = frame_id
        msg.name = list(names)
        msg.position = [float(v) for v in positions]
        return msg
    header = STORE.types['std_msgs/msg/Header'](
        stamp=STORE.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
        frame_id=frame_id)
    empty = np.zeros(0)
    return ROSBAGS_JOINT_STATE(header=header, name=list(names),
                               position=np.asarray(positions, dtype=np.float64),
                               velocity=empty, effort=empty)


def expected_joint_state(names, positions, nanosec):
    """What joint_state_to_array must return (array) or None (must refuse)."""
    if len(positions) != len(names) or len(set(names)) != len(names) or set(names) != set(NAMES):
        return None
    by_name = dict(zip(names, positions))
    values = np.array([by_name[n] for n in NAMES], dtype=np.float64)
    if not np.isfinite(values).all() or (np.abs(values) > BOUND).any() or nanosec >= 10**9:
        return None
    return values


def _read(msg):
    """joint_state_to_array, its refusal as ('refused', message)."""
    try:
        return joint_state_to_array(msg)
    except ValueError as err:
        assert str(err)
        return 'refused', str(err)


@settings(parent=fuzz(MAX_EXAMPLES))
@given(kind=st.sampled_from(KINDS), seed=st.integers(0, 2**32 - 1),
       edits=st.lists(st.tuples(st.integers(0, 70), VALUE), max_size=3),
       resize=st.sampled_from([0, 0, 0, 1, -1, 3, -3]), sec=INT32, nanosec=UINT32)
def test_joint_state_adapter_accepts_exactly_the_valid_messages(
        clip_states, kind, seed, edits, resize, sec, nanosec):
    """Four inputs per example: the message with both classes, and again with
    its names (and their positions) shuffled, which must change nothing."""
    rng = np.random.default_rng(seed)
    names = _names(kind, rng)
    # The positions of a real frame, listed under `names` (unknown names get
    # a plausible value), then faults: edited values and a wrong length.
    by_name = dict(zip(NAMES, clip_states[rng.integers(len(clip_states))]))
    positions = [by_name.get(n, 0.5) for n in names]
    for index, value in edits:
        if index < len(positions):
            positions[index] = value
    if resize > 0:
        positions += [0.1] * resize
    elif resize < 0:
        positions = positions[:max(0, len(positions) + resize)]
    want = expected_joint_state(names, positions, nanosec)
    # Shuffled in pairs (a name keeps its value); unpaired ones stay at the end.
    paired = min(len(names), len(positions))
    perm = rng.permutation(paired)
    shuffled_names = [names[i] for i in perm] + names[paired:]
    shuffled_positions = [positions[i] for i in perm] + positions[paired:]
    for msg_cls in CLASSES:
        for n, p in ((names, positions), (shuffled_names, shuffled_positions)):
            got = _read(_build(msg_cls, n, p, (sec, nanosec)))
            if want is None:
                assert got[0] == 'refused', f'accepted an invalid {kind} message: {n}, {p}'
                continue
            assert got[0] != 'refused', f'refused a valid {kind} message: {got[1]}'
            stamp, values = got
            assert stamp == sec * 10**9 + nanosec
            assert values.shape == (STATE_DIM,) and values.dtype == np.float64
            assert np.isfinite(values).all() and (np.abs(values) <= BOUND).all()
            np.testing.assert_array_equal(values, want)


ROBOT_JOINTS = ['base_x', 'base_y', 'base_yaw', 'arm_1']


@settings(parent=fuzz(MAX_EXAMPLES // 10))
@given(values=st.lists(VALUE, min_size=4, max_size=4), seed=st.integers(0, 2**16))
def test_robot_joint_states_are_bounded_too(values, seed):
    """Joints other than the human state's (a robot's): finite, at most 1e3."""
    perm = np.random.default_rng(seed).permutation(len(ROBOT_JOINTS))
    valid = all(math.isfinite(v) and abs(v) <= 1e3 for v in values)
    for msg_cls in CLASSES:
        msg = _build(msg_cls, [ROBOT_JOINTS[i] for i in perm], [values[i] for i in perm], (1, 0))
        try:
            _, got = joint_state_to_array(msg, ROBOT_JOINTS)
        except ValueError:
            assert not valid
            continue
        assert valid
        np.testing.assert_array_equal(got, values)


# ------------------------------------------------------------- robot poses
def _heading(x, y, z, w):
    """Heading of the x axis rotated by the quaternion (normalised), or None
    when it points straight up or down (no heading)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    u, w = np.array([x, y, z]) / n, w / n
    axis = np.array([1.0, 0.0, 0.0])
    rotated = axis + 2 * np.cross(u, np.cross(u, axis) + w * axis)
    if math.hypot(rotated[0], rotated[1]) < 1e-6:
        return None
    return math.atan2(rotated[1], rotated[0])


QUAT = st.one_of(
    st.tuples(*[st.floats(-1.0, 1.0)] * 4),
    st.tuples(*[VALUE] * 4),
    st.floats(-math.pi, math.pi).map(lambda a: (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))),
    st.tuples(st.floats(-math.pi, math.pi), st.floats(0.9, 1.1)).map(
        lambda a: (0.0, 0.0, a[1] * math.sin(a[0] / 2), a[1] * math.cos(a[0] / 2))))
POSITION = st.tuples(*[st.one_of(VALUE, st.floats(-5.0, 5.0))] * 3)
FRAME = st.sampled_from(['world', 'map', 'odom', '', 'World', 'world ', '/world'])


def _pose_msg(cls, frame_id, sec, nanosec, position, quat):
    if cls in (RclpyOdometry, RclpyPoseStamped):
        msg = cls()
        msg.header.frame_id = frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        pose = msg.pose.pose if cls is RclpyOdometry else msg.pose
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
        o = pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quat)
        return msg
    t = STORE.types
    pose = t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](*[float(v) for v in position]),
        orientation=t['geometry_msgs/msg/Quaternion'](*[float(v) for v in quat]))
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec, nanosec),
                                      frame_id=frame_id)
    if cls is ROSBAGS_POSE_STAMPED:
        return cls(header=header, pose=pose)
    cov = np.zeros(36)
    twist = t['geometry_msgs/msg/TwistWithCovariance'](
        twist=t['geometry_msgs/msg/Twist'](t['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0),
                                           t['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0)),
        covariance=cov)
    return cls(header=header, child_frame_id='base_link',
               pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=cov),
               twist=twist)


@settings(parent=fuzz(MAX_EXAMPLES // 2))
@given(odometry=st.booleans(), frame_id=FRAME, sec=INT32 | st.just(0),
       nanosec=UINT32 | st.just(0), position=POSITION, quat=QUAT)
def test_robot_pose_adapters_accept_exactly_the_valid_poses(odometry, frame_id, sec, nanosec,
                                                           position, quat):
    """Odometry or a goal PoseStamped, each with both classes."""
    norm2 = sum(v * v for v in quat)
    valid = (frame_id == 'world' and nanosec < 10**9
             and not (odometry and sec == 0 and nanosec == 0)
             and all(math.isfinite(v) and abs(v) <= 1e3 for v in position)
             and all(math.isfinite(v) for v in quat) and abs(norm2 - 1.0) <= 1e-2)
    read = odometry_to_pose if odometry else pose_stamped_to_pose
    classes = ((RclpyOdometry, ROSBAGS_ODOMETRY) if odometry
               else (RclpyPoseStamped, ROSBAGS_POSE_STAMPED))
    for cls in classes:
        msg = _pose_msg(cls, frame_id, sec, nanosec, position, quat)
        try:
            pose = read(msg, 'world')
        except FrameMismatchError:
            assert frame_id != 'world'
            continue
        except ValueError as err:
            assert not valid, f'refused a valid pose: {err}'
            continue
        assert valid, f'accepted {frame_id!r} {sec}.{nanosec} {position} {quat}'
        assert pose.frame_id == 'world' and pose.stamp_ns == sec * 10**9 + nanosec
        np.testing.assert_array_equal(pose.position, position)
        assert np.isfinite(pose.position).all()
        assert np.abs(pose.position).max() <= limits.MAX_BASE_POSITION
        assert -math.pi <= pose.yaw <= math.pi
        heading = _heading(*quat)
        if heading is not None:
            assert math.isclose(math.cos(pose.yaw), math.cos(heading), abs_tol=1e-6)
            assert math.isclose(math.sin(pose.yaw), math.sin(heading), abs_tol=1e-6)
