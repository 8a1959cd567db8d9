"""The bag player node against real subscribers over a real (local) DDS graph."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from nav_msgs.msg import Path as PathMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from hmp_ros.bag_io import read_human_bag, write_human_bag
from hmp_ros.kinematics import HumanModel
from hmp_ros.live_evaluation import LiveEvaluation, offline_network_forecast
from hmp_ros.sample_bags import shipped_walking_bags
from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from hmp_ros_nodes.bag_player import BagPlayer, BagPlayerError
from msg_adapters.path import poses_to_path
from msg_adapters.trajectory import arrays_to_joint_trajectory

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
        spin_until(executor, lambda: bool(recorder.descriptions), timeout_s=15)  # transient local; slow under load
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


# ------------------------------------------------------------------ evaluation
FRAME_S = 1 / 30
TIMES_NS = np.round(np.arange(1, 31) * 1e9 / 30).astype(np.int64)
SHIFT = 0.05   # m, along x: every key point off by 5 cm


class FakePredictor(Node):
    """Answers every state with hand-made predictions and plans built from the bag itself.

    Even frames: the true future on /human/network_trajectory and the future
    shifted by SHIFT on /human/predicted_trajectory ('optimised'); odd
    frames: the true future on /human/predicted_trajectory only ('network').
    One plan per frame, 3 m beside the person, except at frame 45: through
    the pelvis.
    """

    def __init__(self, context, recording):
        super().__init__('hmp_test_fake_predictor', context=context)
        self.recording = recording
        self.index = {int(s): i for i, s in enumerate(recording.stamps_ns)}
        self.points = HumanModel.from_urdf_string(recording.urdf).key_points(recording.states)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.published = self.create_publisher(JointTrajectory, '/human/predicted_trajectory',
                                               reliable)
        self.network = self.create_publisher(JointTrajectory, '/human/network_trajectory',
                                             reliable)
        self.plans = self.create_publisher(PathMsg, '/robot/planned_path', reliable)
        self.create_subscription(JointState, '/human/joint_states', self._on_state, reliable)

    def _on_state(self, msg):
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        i = self.index[stamp]
        if i < 29:
            return
        future = self.recording.states[np.minimum(np.arange(i + 1, i + 31), len(self.recording) - 1)]
        if i % 2 == 0:
            shifted = future.copy()
            shifted[:, 0] += SHIFT
            self.published.publish(arrays_to_joint_trajectory(JointTrajectory, stamp, TIMES_NS,
                                                              shifted))
            self.network.publish(arrays_to_joint_trajectory(JointTrajectory, stamp, TIMES_NS,
                                                            future))
        else:
            self.published.publish(arrays_to_joint_trajectory(JointTrajectory, stamp, TIMES_NS,
                                                              future))
        rows = np.minimum(np.arange(i, i + 31), len(self.recording) - 1)
        xy = self.points[rows, 0, :2] + [0.0, 3.0]
        if i == 45:
            xy[5] = self.points[i + 5, 0, :2]
        stamps = stamp + np.concatenate([[0], TIMES_NS])
        self.plans.publish(poses_to_path(PathMsg, stamps, xy, np.zeros(31), 'world', stamp))


def test_evaluating_player_scores_both_topics_and_plans(tmp_path, context):
    """Real messages on the three topics the player listens to, from a real clip."""
    walk = read_human_bag(shipped_walking_bags()[0])
    bag = write_human_bag(tmp_path / 'dataset-2_walk_active_004.mcap',
                          walk.stamps_ns[:70] + 10**9, walk.states[:70], walk.urdf)
    recording = read_human_bag(bag)
    fake = FakePredictor(context, recording)
    player = make_player(context, bag, rate_scale=2.0, wait_for_subscribers=1, evaluate=True,
                         report=str(tmp_path / 'report'), evaluate_grace_s=2.0)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(fake)
    executor.add_node(player)
    try:
        assert spin_until(executor, lambda: player.done, timeout_s=30)
    finally:
        executor.shutdown()
        player.destroy_node()
        fake.destroy_node()
    report = json.loads((tmp_path / 'report' / 'report.json').read_text())
    assert report == json.loads(json.dumps(player.report))
    assert (tmp_path / 'report' / 'body_error.png').is_file()
    live = report['live']
    # Windows ending at frames 29..39 have their whole second of future in the bag.
    assert report['n_windows'] == 11 and live['windows'] == {'network': 11, 'optimised': 5}
    assert live['skipped'] == {'beyond_end': 30}
    assert live['answered_frames'] == 41 and live['answered_fraction'] == 1.0
    np.testing.assert_allclose(report['methods']['network']['body'], 0.0, atol=1e-9)
    np.testing.assert_allclose(report['methods']['optimised']['body'], 9 * SHIFT, atol=1e-9)
    np.testing.assert_allclose(report['methods']['optimised']['wrist'], SHIFT, atol=1e-9)
    assert report['methods']['zero_velocity']['body'][-1] > 1.0
    plan = live['robot_plan']
    assert plan['received'] == 41 and plan['scored'] == 41 and plan['collisions'] == 1
    assert plan['min_distance'] == pytest.approx(-0.3, abs=1e-9)
    for kind in ('trajectory', 'network_trajectory', 'plan'):
        latency = live['latency'][kind]
        assert latency['n'] > 0 and 0.0 < latency['p50_ms'] <= latency['max_ms'] < 1000.0
    assert live['invalid_messages'] == 0


def test_evaluation_defaults_are_the_cores():
    from hmp_ros.evaluation.forecast import HORIZONS_MS
    from hmp_ros import live_evaluation
    from hmp_ros_nodes import bag_player

    assert bag_player.DEFAULT_HORIZONS_MS == tuple(float(h) for h in HORIZONS_MS)
    assert bag_player.DEFAULT_ROBOT_RADIUS == live_evaluation.DEFAULT_ROBOT_RADIUS
    assert bag_player.DEFAULT_SAFETY_DISTANCE == live_evaluation.DEFAULT_SAFETY_DISTANCE
    assert bag_player.FRAME_ID == live_evaluation.FRAME_ID


def test_evaluate_needs_a_finite_replay(tmp_path, context):
    bag = write_human_bag(tmp_path / 'h.mcap', *motion(40, 30.0), None)
    with pytest.raises(BagPlayerError, match='loop:=false'):
        make_player(context, bag, evaluate=True, loop=True)
    with pytest.raises(BagPlayerError, match='horizons'):
        make_player(context, bag, evaluate=True, horizons_ms=[0.0, 500.0])


def test_replay_evaluation_with_the_real_predictor(tmp_path):
    """Predictor and player in their own processes; live network errors = offline."""
    bag = shipped_walking_bags()[0]
    model = REPO_ROOT / 'models' / 'hmp_default.safetensors'
    out = tmp_path / 'report'
    # One torch thread: on a shared two-core machine, spinning OpenMP workers of
    # several processes slow a prediction down by orders of magnitude.
    env = dict(_env(), OMP_NUM_THREADS='1')
    predictor = subprocess.Popen(
        [sys.executable, '-m', 'hmp_ros_nodes.predictor_node', '--ros-args',
         '-p', f'model_path:={model}', '-p', 'rate_hz:=30.0'],
        env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        # Half speed leaves the predictor room on a loaded machine; stamps, and so
        # the scored windows, are the recording's whatever the speed.
        player = subprocess.run(
            _player_cmd('-p', f'bag:={bag}', '-p', 'wait_for_subscribers:=1',
                        '-p', 'rate_scale:=0.5', '-p', 'evaluate:=true',
                        '-p', f'report:={out}', '-p', 'evaluate_grace_s:=1.0'),
            env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    finally:
        predictor.send_signal(2)
        try:
            predictor_output, _ = predictor.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            predictor.kill()
            predictor_output, _ = predictor.communicate()
    assert player.returncode == 0, player.stdout + player.stderr + predictor_output
    assert 'network (b)' in player.stdout and 'answered' in player.stdout
    report = json.loads((out / 'report.json').read_text())
    live = report['live']
    # Most frames are answered (not all: frame 0 of a converted bag is stamped 0, which the
    # predictor refuses as unstamped, and two cores shared with other work slow it down).
    assert live['answered_fraction'] >= 0.6, (player.stdout, player.stderr, predictor_output)
    assert live['answered_frames'] == live['trajectories']   # every answer was for a frame
    assert report['n_windows'] >= 60 and live['windows']['optimised'] == 0
    # Frames the predictor answered late, continued from a newer cycle (its default
    # late_answers), are not forecasts from their own window: skipped as such.
    assert set(live['skipped']) <= {'beyond_end', 'continued'}
    assert live['latency']['trajectory']['p50_ms'] < 500
    offline = offline_network_forecast(LiveEvaluation.from_recording(read_human_bag(bag)),
                                       model, live['window_stamps_ns'])
    for row in ('body', 'wrist'):
        np.testing.assert_allclose(report['methods']['network'][row],
                                   offline['methods']['network'][row], rtol=0.05)
    # The shipped network beats both baselines at 1 s on this real walk.
    body = {name: rows['body'][-1] for name, rows in report['methods'].items()}
    assert body['network'] < min(body['zero_velocity'], body['constant_velocity'])
