"""JointState <-> state array, with rclpy's and rosbags' message classes."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState as RclpyJointState

from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from msg_adapters.joint_state import array_to_joint_state, joint_state_to_array
from msg_adapters.time import ns_to_stamp_fields, stamp_to_ns

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS_JOINT_STATE = TYPESTORE.types['sensor_msgs/msg/JointState']
MSG_CLASSES = pytest.mark.parametrize(
    'msg_cls', [RclpyJointState, ROSBAGS_JOINT_STATE], ids=['rclpy', 'rosbags'])


def _state(seed: int = 0) -> np.ndarray:
    return np.sin(np.arange(STATE_DIM) * 0.37 + seed) * (1.0 + 0.01 * seed)


@MSG_CLASSES
def test_round_trip_keeps_stamp_names_and_positions(msg_cls):
    state = _state(3)
    msg = array_to_joint_state(msg_cls, 12_345_678_901, state, frame_id='map')
    assert list(msg.name) == list(STATE_NAMES)
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 345_678_901
    assert msg.header.frame_id == 'map'
    assert len(msg.velocity) == 0 and len(msg.effort) == 0
    stamp, positions = joint_state_to_array(msg)
    assert stamp == 12_345_678_901
    assert positions.dtype == np.float64 and positions.shape == (STATE_DIM,)
    np.testing.assert_array_equal(positions, state)


def test_rosbags_message_survives_cdr_serialisation():
    state = _state(1)
    msg = array_to_joint_state(ROSBAGS_JOINT_STATE, 5, state)
    raw = TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState')
    back = TYPESTORE.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    stamp, positions = joint_state_to_array(back)
    assert stamp == 5
    np.testing.assert_array_equal(positions, state)


@MSG_CLASSES
def test_names_in_another_order_are_reordered(msg_cls):
    state = _state(2)
    perm = np.random.default_rng(0).permutation(STATE_DIM)
    shuffled_names = [STATE_NAMES[i] for i in perm]
    msg = array_to_joint_state(msg_cls, 0, state[perm], names=shuffled_names)
    _, positions = joint_state_to_array(msg)
    np.testing.assert_array_equal(positions, state)


def test_custom_name_subset():
    names = ['b', 'a']
    msg = array_to_joint_state(RclpyJointState, 0, [2.0, 1.0], names=names)
    _, positions = joint_state_to_array(msg, names=['a', 'b'])
    np.testing.assert_array_equal(positions, [1.0, 2.0])


def _raw(names, positions, stamp=(0, 0)):
    msg = RclpyJointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.name = list(names)
    msg.position = [float(p) for p in positions]
    return msg


def test_missing_and_extra_names_are_named_in_the_error():
    names = list(STATE_NAMES)
    names[10] = 'tailRotX'
    with pytest.raises(ValueError) as err:
        joint_state_to_array(_raw(names, _state()))
    text = str(err.value)
    assert STATE_NAMES[10] in text and 'missing 1' in text
    assert 'tailRotX' in text and 'unexpected 1' in text


def test_too_few_names_reports_missing():
    with pytest.raises(ValueError, match='missing 1'):
        joint_state_to_array(_raw(STATE_NAMES[:-1], _state()[:-1]))


def test_length_mismatch():
    with pytest.raises(ValueError, match='66 names but 65 positions'):
        joint_state_to_array(_raw(STATE_NAMES, _state()[:-1]))


def test_duplicate_names():
    names = list(STATE_NAMES)
    names[1] = names[0]
    with pytest.raises(ValueError, match='duplicate.*baseTransX'):
        joint_state_to_array(_raw(names, _state()))


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_positions(bad):
    state = _state()
    state[7] = bad
    with pytest.raises(ValueError, match=f'non-finite.*{STATE_NAMES[7]}'):
        joint_state_to_array(_raw(STATE_NAMES, state))


def test_empty_message():
    with pytest.raises(ValueError, match='empty'):
        joint_state_to_array(RclpyJointState())


def test_array_to_joint_state_rejects_bad_arrays():
    with pytest.raises(ValueError, match='expected 66 positions'):
        array_to_joint_state(RclpyJointState, 0, np.zeros(65))
    with pytest.raises(ValueError, match='finite'):
        array_to_joint_state(ROSBAGS_JOINT_STATE, 0, np.full(STATE_DIM, np.nan))


@pytest.mark.parametrize('ns, sec, nanosec', [
    (0, 0, 0),
    (1_999_999_999, 1, 999_999_999),
    (-1, -1, 999_999_999),
    ((2**31 - 1) * 10**9, 2**31 - 1, 0),
])
def test_time_conversion(ns, sec, nanosec):
    fields = ns_to_stamp_fields(ns)
    assert fields == {'sec': sec, 'nanosec': nanosec}
    msg = RclpyJointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    assert stamp_to_ns(msg.header.stamp) == ns


def test_time_conversion_rejects_out_of_range_and_fractions():
    with pytest.raises(ValueError, match='int32'):
        ns_to_stamp_fields(2**31 * 10**9)
    with pytest.raises(ValueError, match='integer'):
        ns_to_stamp_fields(1.5)


@pytest.mark.parametrize('index, value', [
    (10, 1e30), (10, -1e30), (4, 2 * np.pi + 1e-9), (0, 1000.5), (2, -2e3), (65, 1e308)])
def test_finite_but_absurd_positions_are_refused_naming_the_joint(index, value):
    state = _state()
    state[index] = value
    with pytest.raises(ValueError, match=f'beyond the physical limits .*{STATE_NAMES[index]}'):
        joint_state_to_array(_raw(STATE_NAMES, state))


def test_the_limits_themselves_are_accepted():
    state = _state()
    state[:3] = [1e3, -1e3, 1e3]
    state[3:] = 2 * np.pi * np.sign(state[3:])
    _, positions = joint_state_to_array(_raw(STATE_NAMES, state))
    np.testing.assert_array_equal(positions, state)


def test_other_joints_are_bounded_by_1e3():
    _, positions = joint_state_to_array(_raw(['x', 'yaw'], [999.0, -7.0]), names=['x', 'yaw'])
    np.testing.assert_array_equal(positions, [999.0, -7.0])
    with pytest.raises(ValueError, match='yaw = -1.5e\\+03'):
        joint_state_to_array(_raw(['x', 'yaw'], [1.0, -1500.0]), names=['x', 'yaw'])
