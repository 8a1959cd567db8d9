"""The bag player node against real subscribers over a real (local) DDS graph."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hmp_ros.bag_io import write_human_bag
from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from hmp_ros_nodes.bag_player import BagPlayer, BagPlayerError

REPO_ROOT = Path(__file__).resolve().parents[2]
URDF = '<robot name="human"><link name="base"/></robot>'
T0_NS = 1_000_000_000_000


def motion(n: int, hz: float):
    t = np.arange(n) / hz
    states = np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(STATE_DIM)[None, :] * 0.3)
    return T0_NS + np.round(t * 1e9).astype(np.int64), states


class Recorder(Node):
    """Collects ``/human/joint_states`` and ``/human/robot_description``."""

    def __init__(self, context):
        super().__init__('hmp_test_recorder', context=context)
        self.states = []  # (receive time s, stamp ns, names, positions)
        self.descriptions = []
        self.create_subscription(
            JointState, '/human/joint_states', self._on_state,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(
            String, '/human/robot_description', lambda m: self.descriptions.append(m.data),
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_state(self, msg):
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.states.append((time.monotonic(), stamp, list(msg.name), np.array(msg.position)))


def spin_until(executor, condition, timeout_s=15.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def make_player(context, bag, **params):
    overrides = [Parameter('bag', value=str(bag))]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return BagPlayer(context=context, parameter_overrides=overrides)


def assert_matches_bag(received, stamps, states):
    assert [r[1] for r in received] == stamps.tolist()
    for _, _, names, positions in received:
        assert names == list(STATE_NAMES)
    np.testing.assert_array_equal(np.stack([r[3] for r in received]), states)


@pytest.mark.parametrize('storage_name', ['human.mcap', 'human.db3'])
def test_player_replays_bag_at_recorded_timing(tmp_path, context, storage_name):
    stamps, states = motion(n=16, hz=30.0)  # 0.5 s of motion
    bag = write_human_bag(tmp_path / storage_name, stamps, states, URDF)
    recorder = Recorder(context)
    player = make_player(context, bag, rate_scale=1.0, wait_for_subscribers=1)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)
    executor.add_node(player)
    try:
        assert spin_until(executor, lambda: player.done and len(recorder.states) >= len(stamps))
        spin_until(executor, lambda: bool(recorder.descriptions), timeout_s=3.0)
    finally:
        executor.shutdown()
        player.destroy_node()
        recorder.destroy_node()
    assert_matches_bag(recorder.states, stamps, states)
    assert recorder.descriptions == [URDF]
    # Played in real time: 15 intervals of 1/30 s, not all at once.
    elapsed = recorder.states[-1][0] - recorder.states[0][0]
    assert 0.8 * 0.5 <= elapsed <= 0.5 + 0.5


def test_rate_scale_and_loop(tmp_path, context):
    stamps, states = motion(n=10, hz=20.0)  # 0.45 s, loop period 0.5 s
    bag = write_human_bag(tmp_path / 'loop_dir', stamps, states, URDF)
    recorder = Recorder(context)
    player = make_player(context, bag, rate_scale=4.0, loop=True, wait_for_subscribers=1)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)
    executor.add_node(player)
    try:
        assert spin_until(executor, lambda: len(recorder.states) >= 25)
        assert not player.done  # a looping player never finishes
    finally:
        executor.shutdown()
        player.destroy_node()
        recorder.destroy_node()
    got = recorder.states[:25]
    got_stamps = [r[1] for r in got]
    assert all(b > a for a, b in zip(got_stamps, got_stamps[1:])), 'stamps must keep increasing'
    period = int(stamps[-1] - stamps[0]) + int(np.median(np.diff(stamps)))
    expected = [int(stamps[i % 10]) + (i // 10) * period for i in range(25)]
    assert got_stamps == expected
    np.testing.assert_array_equal(np.stack([r[3] for r in got]), states[[i % 10 for i in range(25)]])
    # 24 scheduled intervals: 2 periods (0.5 s) + 4 frames (0.05 s) = 1.2 s / 4 = 0.3 s.
    elapsed = got[-1][0] - got[0][0]
    assert 0.8 * 0.3 <= elapsed <= 0.3 + 0.5


def test_missing_bag_parameter(context):
    with pytest.raises(BagPlayerError, match="'bag' is required"):
        BagPlayer(context=context)


def test_bag_without_the_topic(tmp_path, context):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'chatter', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        writer.write(conn, 1, store.serialize_cdr(
            store.types['std_msgs/msg/String'](data='x'), 'std_msgs/msg/String'))
    with pytest.raises(BagPlayerError, match='/human/joint_states'):
        make_player(context, tmp_path / 'chatter')


def test_bad_rate_scale(tmp_path, context):
    bag = write_human_bag(tmp_path / 'h.mcap', *motion(3, 10.0), URDF)
    with pytest.raises(BagPlayerError, match='rate_scale'):
        make_player(context, bag, rate_scale=0.0)


def _player_cmd(*ros_args):
    return [sys.executable, '-m', 'hmp_ros_nodes.bag_player', '--ros-args', *ros_args]


def _env():
    env = dict(os.environ)  # carries the conftest's local-only ROS settings
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get('PYTHONPATH')]))
    return env


def test_subprocess_missing_bag_exits_nonzero(tmp_path):
    missing = tmp_path / 'does_not_exist.mcap'
    proc = subprocess.run(_player_cmd('-p', f'bag:={missing}'), env=_env(), cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert 'does_not_exist.mcap' in proc.stderr and 'not found' in proc.stderr


def test_subprocess_player_publishes_to_subscriber(tmp_path, context):
    stamps, states = motion(n=12, hz=60.0)
    bag = write_human_bag(tmp_path / 'sub.mcap', stamps, states, URDF)
    recorder = Recorder(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)
    proc = subprocess.Popen(
        _player_cmd('-p', f'bag:={bag}', '-p', 'wait_for_subscribers:=1'),
        env=_env(), cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got_all = spin_until(executor, lambda: len(recorder.states) >= len(stamps), timeout_s=30)
        spin_until(executor, lambda: bool(recorder.descriptions), timeout_s=5)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        recorder.destroy_node()
    assert got_all, f'received {len(recorder.states)} of {len(stamps)}; player said:\n{output}'
    assert proc.returncode == 0, output
    assert 'playback finished: 12 states' in output
    assert_matches_bag(recorder.states, stamps, states)
    assert recorder.descriptions == [URDF]
