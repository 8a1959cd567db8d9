"""Human bags written and read back with rosbags, both storage plugins."""

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hmp_ros.bag_io import (
    JOINT_STATES_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    HumanBagError,
    read_human_bag,
    write_human_bag,
)
from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from msg_adapters.joint_state import array_to_joint_state

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
URDF = '<?xml version="1.0"?>\n<robot name="human"><link name="base"/></robot>\n'

# (bag name, storage argument): single files by suffix and rosbag2 directories.
LAYOUTS = [
    ('walk.mcap', None),
    ('walk.db3', None),
    ('walk_dir_mcap', 'mcap'),
    ('walk_dir_sqlite', 'sqlite3'),
]


def motion(n: int = 40, hz: float = 30.0, t0_ns: int = 1_700_000_000_000_000_000):
    """Smooth sinusoidal states and evenly spaced stamps."""
    t = np.arange(n) / hz
    phase = np.arange(STATE_DIM) * 0.21
    states = 0.5 * np.sin(2 * np.pi * 0.7 * t[:, None] + phase[None, :])
    states[:, 0:3] = np.stack([0.3 * t, np.cos(t), np.full_like(t, 0.9)], axis=1)
    stamps = t0_ns + np.round(t * 1e9).astype(np.int64)
    return stamps, states


@pytest.mark.parametrize('name, storage', LAYOUTS)
def test_write_then_read_round_trip(tmp_path, name, storage):
    stamps, states = motion()
    path = write_human_bag(tmp_path / name, stamps, states, URDF, storage=storage)
    assert path == tmp_path / name and path.exists()
    rec = read_human_bag(path)
    assert rec.stamps_ns.dtype == np.int64 and rec.states.dtype == np.float64
    np.testing.assert_array_equal(rec.stamps_ns, stamps)
    np.testing.assert_array_equal(rec.states, states)
    assert rec.urdf == URDF
    assert rec.path == path
    assert len(rec) == len(stamps)
    # Nothing but the bag is left next to it (no staging leftovers).
    assert [p.name for p in tmp_path.iterdir()] == [name]


@pytest.mark.parametrize('name, storage', LAYOUTS)
def test_bag_layout_topics_and_header(tmp_path, name, storage):
    stamps, states = motion(5)
    path = write_human_bag(tmp_path / name, stamps, states, URDF, storage=storage)
    if path.suffix:
        assert path.is_file()
    else:
        assert (path / 'metadata.yaml').is_file()
    with AnyReader([path]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == {
            JOINT_STATES_TOPIC: 'sensor_msgs/msg/JointState',
            ROBOT_DESCRIPTION_TOPIC: 'std_msgs/msg/String',
        }
        messages = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                    for c, t, raw in reader.messages()]
    descriptions = [m for topic, _, m in messages if topic == ROBOT_DESCRIPTION_TOPIC]
    assert len(descriptions) == 1 and descriptions[0].data == URDF
    desc_time = next(t for topic, t, _ in messages if topic == ROBOT_DESCRIPTION_TOPIC)
    assert desc_time <= stamps[0]
    states_msgs = [(t, m) for topic, t, m in messages if topic == JOINT_STATES_TOPIC]
    assert [t for t, _ in states_msgs] == stamps.tolist()  # log time == header stamp
    for t, msg in states_msgs:
        assert list(msg.name) == list(STATE_NAMES)
        assert msg.header.frame_id == 'world'
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t


def test_storage_must_match_suffix(tmp_path):
    stamps, states = motion(3)
    with pytest.raises(ValueError, match='sqlite3'):
        write_human_bag(tmp_path / 'x.mcap', stamps, states, URDF, storage='sqlite3')
    with pytest.raises(ValueError, match='storage must be one of'):
        write_human_bag(tmp_path / 'x', stamps, states, URDF, storage='rosbag1')
    assert list(tmp_path.iterdir()) == []


def test_refuses_to_overwrite_unless_asked(tmp_path):
    stamps, states = motion(4)
    for name in ('a.mcap', 'b_dir'):
        path = write_human_bag(tmp_path / name, stamps, states, URDF)
        with pytest.raises(FileExistsError, match='overwrite=True'):
            write_human_bag(path, stamps, states + 1.0, URDF)
        np.testing.assert_array_equal(read_human_bag(path).states, states)
        write_human_bag(path, stamps, states + 1.0, None, overwrite=True)
        rec = read_human_bag(path)
        np.testing.assert_array_equal(rec.states, states + 1.0)
        assert rec.urdf is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.mcap', 'b_dir']


@pytest.mark.parametrize('name', ['fail.mcap', 'fail_dir'])
def test_failure_while_writing_leaves_no_partial_bag(tmp_path, name):
    stamps, states = motion(6)
    # The last stamp passes the input checks but does not fit a ROS Time
    # (int32 seconds), so the writer fails after several messages.
    stamps[-1] = 2**31 * 10**9 + 5
    with pytest.raises(ValueError, match='int32'):
        write_human_bag(tmp_path / name, stamps, states, URDF)
    assert list(tmp_path.iterdir()) == []


def test_failed_overwrite_keeps_the_old_bag(tmp_path):
    stamps, states = motion(6)
    path = write_human_bag(tmp_path / 'keep_dir', stamps, states, URDF)
    bad = stamps.copy()
    bad[-1] = 2**31 * 10**9 + 5
    with pytest.raises(ValueError):
        write_human_bag(path, bad, states * 2, URDF, overwrite=True)
    np.testing.assert_array_equal(read_human_bag(path).states, states)
    assert [p.name for p in tmp_path.iterdir()] == ['keep_dir']


@pytest.mark.parametrize('stamps, states, match', [
    (np.array([], dtype=np.int64), np.zeros((0, STATE_DIM)), 'non-empty'),
    (np.array([0, 1]), np.zeros((2, STATE_DIM - 1)), r'shape \(2, 66\)'),
    (np.array([0, 2, 1]), np.zeros((3, STATE_DIM)), 'strictly increasing'),
    (np.array([0, 0]), np.zeros((2, STATE_DIM)), 'strictly increasing'),
    (np.array([-5, 1]), np.zeros((2, STATE_DIM)), 'non-negative'),
    (np.array([0.5, 1.0]), np.zeros((2, STATE_DIM)), 'whole nanoseconds'),
    (np.array([0, 1]), np.full((2, STATE_DIM), np.nan), 'non-finite'),
])
def test_bad_inputs_are_rejected_before_writing(tmp_path, stamps, states, match):
    with pytest.raises(ValueError, match=match):
        write_human_bag(tmp_path / 'bad.mcap', stamps, states, URDF)
    assert list(tmp_path.iterdir()) == []


def test_missing_bag(tmp_path):
    with pytest.raises(FileNotFoundError, match='nope.mcap'):
        read_human_bag(tmp_path / 'nope.mcap')


def _raw_bag(path: Path, storage: StoragePlugin, messages):
    """A bag written directly with rosbags: ``messages`` = [(topic, type, time, msg)]."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conns = {}
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            writer.write(conns[topic], t, TYPESTORE.serialize_cdr(msg, msgtype))
    return path


@pytest.mark.parametrize('storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_bag_without_the_topic(tmp_path, storage):
    string = TYPESTORE.types['std_msgs/msg/String']
    path = _raw_bag(tmp_path / 'other', storage,
                    [('/chatter', 'std_msgs/msg/String', 1, string(data='hi'))])
    with pytest.raises(HumanBagError, match=r'no /human/joint_states.*/chatter'):
        read_human_bag(path)


def test_wrong_joint_state_names_in_bag(tmp_path):
    js = TYPESTORE.types['sensor_msgs/msg/JointState']
    names = ['shoulder_pan_joint', 'elbow_joint']
    msg = array_to_joint_state(js, 10, [0.1, 0.2], names=names)
    path = _raw_bag(tmp_path / 'robot', StoragePlugin.MCAP,
                    [(JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState', 10, msg)])
    with pytest.raises(HumanBagError) as err:
        read_human_bag(path)
    text = str(err.value)
    assert 'message #0' in text and 'baseTransX' in text and 'shoulder_pan_joint' in text


def test_topic_with_no_messages(tmp_path):
    path = tmp_path / 'empty'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection(JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState', typestore=TYPESTORE)
    with pytest.raises(HumanBagError, match='no messages'):
        read_human_bag(path)


def test_unsorted_stamps_and_reordered_names_are_normalised(tmp_path):
    """A recorder may log late messages and list joints in its own order."""
    stamps, states = motion(8)
    js = TYPESTORE.types['sensor_msgs/msg/JointState']
    perm = np.random.default_rng(1).permutation(STATE_DIM)
    names = [STATE_NAMES[i] for i in perm]
    order = [0, 2, 1, 3, 5, 4, 7, 6]  # header stamps out of order in the log
    messages = [
        (JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState', 1000 + k,
         array_to_joint_state(js, int(stamps[i]), states[i][perm], names=names))
        for k, i in enumerate(order)
    ]
    path = _raw_bag(tmp_path / 'recorded.db3', StoragePlugin.SQLITE3, messages)
    # rosbags made a directory 'recorded.db3/'; read it as a directory bag.
    rec = read_human_bag(path)
    np.testing.assert_array_equal(rec.stamps_ns, stamps)
    np.testing.assert_array_equal(rec.states, states)
    assert rec.urdf is None
