"""The predictor node over a real (local) DDS graph, with a real tiny network."""

import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from hmp_ros import state as state_layout
from hmp_ros.kinematics import HumanModel
from hmp_ros.resources import config_path
from hmp_ros.scene.primitives import Scene, Sphere
from hmp_ros.skeleton import DEFAULT_OFFSETS, KEY_POINT_INDEX, STATE_NAMES
from hmp_ros.synth import synthesize
from tiny_checkpoint import save_tiny_checkpoint, strided_windows
from hmp_ros_nodes.predictor_node import PredictorNode, PredictorNodeError
from msg_adapters.joint_state import array_to_joint_state
from msg_adapters.markers import markers_from_scene

REPO_ROOT = Path(__file__).resolve().parents[2]

RATE = 30.0
T0_NS = 1_000_000_000_000
FRAME_NS = 1e9 / RATE


@pytest.fixture(autouse=True, scope='module')
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture(scope='module')
def motion():
    return synthesize(4.0, seed=7, rate=RATE)


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory, motion):
    """A tiny real network (hidden 16) saved with the project's checkpoint API."""
    windows = strided_windows(state_layout.urdf_to_expmap(motion, time_axis=0), 10)
    return save_tiny_checkpoint(tmp_path_factory.mktemp('model') / 'tiny.safetensors', windows,
                                seed=1, rate=RATE)


class Harness(Node):
    """Publishes the human's states (and a goal/description); records the node's output."""

    def __init__(self, context):
        super().__init__('hmp_test_predictor_harness', context=context)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.states_pub = self.create_publisher(JointState, '/human/joint_states', reliable)
        self.goal_pub = self.create_publisher(PointStamped, '/human/goal', 10)
        self.obstacles_pub = self.create_publisher(MarkerArray, '/scene/obstacles', 10)
        self.description_pub = self.create_publisher(
            String, '/human/robot_description',
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.lock = threading.Lock()
        self.trajectories, self.markers, self.diagnostics = [], [], []
        self.network_trajectories = []
        self.create_subscription(JointTrajectory, '/human/predicted_trajectory',
                                 self._keep(self.trajectories), 10)
        self.create_subscription(JointTrajectory, '/human/network_trajectory',
                                 self._keep(self.network_trajectories), 10)
        self.create_subscription(MarkerArray, '/human/predicted_key_points',
                                 self._keep(self.markers), 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._keep(self.diagnostics), 50)

    def _keep(self, into):
        def callback(msg):
            with self.lock:
                into.append(msg)
        return callback

    def publish_state(self, stamp_ns, state):
        self.states_pub.publish(array_to_joint_state(JointState, int(stamp_ns), state))

    def latest(self, what):
        with self.lock:
            return what[-1] if what else None

    def last_diagnostic_values(self):
        diag = self.latest(self.diagnostics)
        return {} if diag is None else {kv.key: kv.value for kv in diag.status[0].values}


class Running:
    """The harness and the predictor in one executor, spinning in a thread."""

    def __init__(self, context, checkpoint, **params):
        overrides = [Parameter('model_path', value=str(checkpoint))]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.harness = Harness(context)
        self.node = PredictorNode(context=context, parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.harness)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)

    def __enter__(self):
        self.thread.start()
        deadline = time.monotonic() + 10
        while self.harness.states_pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the predictor never subscribed'
            time.sleep(0.02)
        return self

    def __exit__(self, *exc):
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.harness.destroy_node()

    def stream(self, motion, start, count, period_s=0.01):
        for i in range(start, start + count):
            self.harness.publish_state(T0_NS + round(i * FRAME_NS), motion[i])
            time.sleep(period_s)
        return T0_NS + round((start + count - 1) * FRAME_NS)

    def wait_for(self, condition, timeout_s=10.0):
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True


def stamp_ns(stamp):
    return stamp.sec * 10**9 + stamp.nanosec


def trajectory_for(harness, last_ns):
    traj = harness.latest(harness.trajectories)
    return traj if traj is not None and stamp_ns(traj.header.stamp) == last_ns else None


def markers_for(harness, last_ns):
    """The newest key-point markers of the prediction from ``last_ns`` (answers to
    earlier frames owed one may be published after it, and the markers of a
    prediction follow its trajectory)."""
    with harness.lock:
        for msg in reversed(harness.markers):
            if msg.markers and stamp_ns(msg.markers[0].header.stamp) == last_ns:
                return msg
    return None


def test_publishes_predicted_trajectory_key_points_and_diagnostics(context, checkpoint, motion):
    with Running(context, checkpoint, rate_hz=20.0) as run:
        run.stream(motion, 0, 20)
        time.sleep(0.2)
        assert run.harness.latest(run.harness.trajectories) is None  # < 1 s of history
        assert run.wait_for(lambda: run.harness.last_diagnostic_values().get('ready') == 'false')
        last = run.stream(motion, 20, 25)          # 45 states in all
        assert run.wait_for(lambda: trajectory_for(run.harness, last) is not None), \
            f'no trajectory for the last state; diagnostics {run.harness.last_diagnostic_values()}'
        traj = trajectory_for(run.harness, last)
        assert run.wait_for(lambda: markers_for(run.harness, last) is not None)
        markers = markers_for(run.harness, last)
        assert run.wait_for(lambda: run.harness.last_diagnostic_values().get(
            'last_prediction_stamp_ns') == str(last))
        diag = run.harness.last_diagnostic_values()
        prediction = run.node.last_prediction

    assert list(traj.joint_names) == list(STATE_NAMES)
    assert traj.header.frame_id == 'world'
    assert len(traj.points) == 30
    positions = np.array([p.positions for p in traj.points])
    assert positions.shape == (30, 66) and np.all(np.isfinite(positions))
    np.testing.assert_array_equal(positions, prediction.states_urdf)
    times = np.array([stamp_ns(p.time_from_start) for p in traj.points])
    assert abs(times[0] - FRAME_NS) <= 1
    np.testing.assert_allclose(np.diff(times), FRAME_NS, atol=1)  # 1/30 s (ns rounding)
    # The prediction continues the observed motion: the first frame is near the last state.
    human = HumanModel.default()
    jump = np.linalg.norm(human.key_points(positions[:1]) - human.key_points(motion[44:45]), axis=-1)
    assert jump.max() < 0.2

    assert len(markers.markers) == 9
    for marker in markers.markers:
        assert marker.type == Marker.LINE_STRIP and marker.header.frame_id == 'world'
        assert len(marker.points) == 30
    wrist = markers.markers[KEY_POINT_INDEX['rWrist']].points[-1]
    np.testing.assert_allclose([wrist.x, wrist.y, wrist.z],
                               prediction.key_points[-1, KEY_POINT_INDEX['rWrist']], atol=1e-9)

    for key in ('predict_time_ms', 'solve_time_ms', 'fell_back', 'invalid_messages',
                'dropped_duplicates', 'dropped_out_of_order'):
        assert key in diag
    assert diag['fell_back'] == 'false' and diag['invalid_messages'] == '0'
    assert float(diag['predict_time_ms']) > 0
    # No /human/robot_description came: the default adult, flagged.
    assert diag['human_model'] == 'default_human' and diag['human_model_default'] == 'true'


def test_bad_messages_do_not_kill_the_node(context, checkpoint, motion):
    with Running(context, checkpoint, horizon=12, rate_hz=20.0) as run:
        first = run.stream(motion, 0, 35)
        assert run.wait_for(lambda: trajectory_for(run.harness, first) is not None)
        bad = JointState(name=['baseTransX'], position=[0.0, 1.0])       # 1 name, 2 values
        bad.header.stamp.sec = 2000
        bad.header.frame_id = 'world'
        run.harness.states_pub.publish(bad)
        nan = array_to_joint_state(JointState, T0_NS + round(35 * FRAME_NS), motion[35])
        nan.position[7] = math.nan
        run.harness.states_pub.publish(nan)
        run.harness.publish_state(first, motion[34])                    # duplicate stamp
        assert run.wait_for(lambda: run.node.invalid_messages == 2)
        last = run.stream(motion, 36, 6)
        assert run.wait_for(lambda: trajectory_for(run.harness, last) is not None), \
            'the node stopped predicting after bad messages'
        assert run.wait_for(lambda: run.harness.last_diagnostic_values().get(
            'invalid_messages') == '2')
        diag = run.harness.last_diagnostic_values()
        traj = trajectory_for(run.harness, last)
    assert diag['dropped_duplicates'] == '1'
    assert len(traj.points) == 12
    assert np.all(np.isfinite([p.positions for p in traj.points]))


def test_goal_optimisation_and_robot_description(context, checkpoint, motion):
    tall = HumanModel({j: 1.1 * np.asarray(v) for j, v in DEFAULT_OFFSETS.items()}, name='tall')
    with Running(context, checkpoint, horizon=15, rate_hz=5.0, optimise=True) as run:
        run.harness.description_pub.publish(String(data=tall.to_urdf()))
        assert run.wait_for(lambda: run.node.online.human.name == 'tall')
        run.harness.description_pub.publish(String(data='<robot name="x"/>'))  # kept: 'tall'
        goal = PointStamped()
        goal.header.frame_id = 'world'
        goal.point.x, goal.point.y, goal.point.z = 0.4, -0.5, 1.3
        run.harness.goal_pub.publish(goal)
        assert run.wait_for(lambda: run.node.online.goal() is not None)
        run.harness.obstacles_pub.publish(markers_from_scene(
            Scene([Sphere([2.0, 2.0, 1.0], 0.3)]), MarkerArray, Marker))
        assert run.wait_for(lambda: run.node.online.scene is not None)
        last = run.stream(motion, 0, 32)
        assert run.wait_for(lambda: trajectory_for(run.harness, last) is not None)
        assert run.wait_for(lambda: run.harness.last_diagnostic_values().get(
            'last_prediction_stamp_ns') == str(last))
        diag = run.harness.last_diagnostic_values()
        prediction = run.node.last_prediction
    assert run.node.online.human.name == 'tall'
    assert diag['human_model'] == 'tall' and diag['human_model_default'] == 'false'
    assert len(run.node.online.scene) == 1
    assert prediction.optimised and diag['optimised'] == 'true' and 'solver_status' in diag
    assert float(diag['solve_time_ms']) > 0


def test_goal_rows_are_prepared_between_cycles(context, checkpoint, motion, tmp_path):
    # One step a cycle (as when the budget allows no more) and carried_cycles 1:
    # every other cycle's goal rows are due for a refresh, which the node runs
    # after publishing, in the rest of the tick (/diagnostics counts it).
    settings = yaml.safe_load(config_path('optimization.yaml').read_text())
    # exact_min_budget null: rows are carried even with the node's 50 ms a solve;
    # five candidates after them, so that the tiny network's carried step lowers
    # the cost (as in test_online's config).
    settings['solver'].update(carried_cycles=1, max_iterations=1, secant_steps=0,
                              exact_min_budget=None, carried_trial_steps=5)
    yaml_path = tmp_path / 'carried_1.yaml'
    yaml_path.write_text(yaml.safe_dump(settings))
    # 5 Hz (the tick runs at the faster of rate_hz and plan_rate_hz): a 200 ms tick
    # holds a cycle and its preparation on a slow CPU too (at 10 Hz a 2-core 2 GHz
    # VM's 60-70 ms cycle left too little of the tick, so every preparation was
    # skipped and each cycle linearised instead).
    with Running(context, checkpoint, horizon=15, rate_hz=5.0, plan_rate_hz=5.0,
                 optimise=True, config=str(yaml_path)) as run:
        goal = PointStamped()
        goal.header.frame_id = 'world'
        goal.point.x, goal.point.y, goal.point.z = 0.4, -0.5, 1.3
        run.harness.goal_pub.publish(goal)
        assert run.wait_for(lambda: run.node.online.goal() is not None)
        run.stream(motion, 0, 60, period_s=1 / 30)
        assert run.wait_for(lambda: int(run.harness.last_diagnostic_values().get(
            'solver_preparations', 0)) >= 2), run.harness.last_diagnostic_values()
        diag = run.harness.last_diagnostic_values()
    assert diag['optimised'] == 'true'
    assert int(diag['solver_preparations_skipped']) >= 0


def test_the_tick_follows_rate_hz_without_a_planner(context, checkpoint):
    """plan:=false: every tick is a prediction cycle at rate_hz, however fast
    plan_rate_hz is; with a planner the tick runs at the faster of the two."""
    periods = {}
    for plan in (False, True):
        node = PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(checkpoint)), Parameter('plan', value=plan),
            Parameter('rate_hz', value=5.0), Parameter('plan_rate_hz', value=20.0)])
        try:
            periods[plan] = node._timer.timer_period_ns
        finally:
            node.destroy_node()
    assert periods == {False: 200_000_000, True: 50_000_000}


def test_predictions_follow_rate_hz_below_plan_rate_hz(context, checkpoint, motion):
    """rate_hz 5 with plan_rate_hz 20 (a planner, no robot yet): the tick runs at
    20 Hz for plans, the predictions at 5 Hz (about 10 over 2 s, not 40)."""
    with Running(context, checkpoint, horizon=15, rate_hz=5.0, plan_rate_hz=20.0) as run:
        run.stream(motion, 0, 40, period_s=1 / 30)        # the history's first second
        assert run.wait_for(lambda: run.node.predictions > 0)
        before, ticks = run.node.predictions, run.node.cycles
        run.stream(motion, 40, 60, period_s=1 / 30)       # 2 s more
        made, ticked = run.node.predictions - before, run.node.cycles - ticks
    assert 4 <= made <= 16, made
    assert ticked > 2 * made, (ticked, made)


@pytest.mark.parametrize('mode', ['continued', 'own_history'])
def test_frames_a_cycle_missed_are_answered_by_late_answers(context, checkpoint, motion, mode):
    """A stream far faster than rate_hz 5: each cycle owes a frame per 0.2 s of
    stamps. Continued (the default), their trajectories are the tail of the newest
    prediction, starting after the frames observed since; with own_history each
    is a whole horizon from its own frame."""
    params = {} if mode == 'continued' else {'late_answers': mode}
    with Running(context, checkpoint, horizon=15, rate_hz=5.0, plan=False, **params) as run:
        run.stream(motion, 0, 32)
        assert run.wait_for(lambda: run.node.predictions > 0)
        last = run.stream(motion, 32, 40)
        assert run.wait_for(lambda: trajectory_for(run.harness, last) is not None)
        with run.harness.lock:
            cycles = {int(kv.value) for d in run.harness.diagnostics for kv in d.status[0].values
                      if kv.key == 'last_prediction_stamp_ns'}
            late = [t for t in run.harness.trajectories if stamp_ns(t.header.stamp) not in cycles]
    assert late, 'no frame was answered late'
    for traj in late:
        first = traj.points[0].time_from_start
        first_frames = round((first.sec * 1e9 + first.nanosec) / FRAME_NS)
        if mode == 'continued':
            # m frames behind the cycle: 15 - m points, the first m + 1 frames on
            assert 1 <= len(traj.points) < 15 and first_frames == 16 - len(traj.points)
        else:
            assert len(traj.points) == 15 and first_frames == 1


def test_late_answers_bent_by_a_carried_delta_come_with_the_networks(context, checkpoint,
                                                                     motion):
    """own_history with a goal: a frame answered late carries the newest solve's
    delta, so the network's own prediction of that frame is published beside it
    on /human/network_trajectory (a replay then scores the late answer as bent,
    not as the network's)."""
    with Running(context, checkpoint, horizon=15, rate_hz=5.0, plan=False, optimise=True,
                 late_answers='own_history') as run:
        goal = PointStamped()
        goal.header.frame_id = 'world'
        goal.point.x, goal.point.y, goal.point.z = 0.4, -0.5, 1.3
        run.harness.goal_pub.publish(goal)
        assert run.wait_for(lambda: run.node.online.goal() is not None)
        run.stream(motion, 0, 32)
        assert run.wait_for(lambda: run.node.last_prediction is not None
                            and run.node.last_prediction.optimised)
        solved = run.node.last_prediction.last_stamp_ns
        last = run.stream(motion, 32, 44)
        assert run.wait_for(lambda: trajectory_for(run.harness, last) is not None)
        with run.harness.lock:
            cycles = {int(kv.value) for d in run.harness.diagnostics for kv in d.status[0].values
                      if kv.key == 'last_prediction_stamp_ns'}
            published = {stamp_ns(t.header.stamp): t for t in run.harness.trajectories}
            network = {stamp_ns(t.header.stamp): t for t in run.harness.network_trajectories}
    late = sorted(s for s in published if s > solved and s not in cycles)
    assert late, 'no frame was answered late after the solved cycle'
    for stamp in late:
        assert stamp in network, f'late answer {stamp} has no network trajectory beside it'
        bent = np.array([p.positions for p in published[stamp].points])
        plain = np.array([p.positions for p in network[stamp].points])
        assert bent.shape == plain.shape and np.abs(bent - plain).max() > 1e-6


def test_startup_errors(context, checkpoint, tmp_path):
    with pytest.raises(PredictorNodeError, match='not found'):
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(tmp_path / 'missing.safetensors'))])
    broken = tmp_path / 'broken.safetensors'
    broken.write_bytes(b'not a checkpoint')
    with pytest.raises(PredictorNodeError, match='broken.safetensors') as err:
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(broken))])
    assert str(err.value).count('broken.safetensors') == 1   # the path once, not twice
    with pytest.raises(PredictorNodeError, match='key point'):
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(checkpoint)),
            Parameter('goal_key_point', value='nose')])
    with pytest.raises(PredictorNodeError, match="'horizon' must be an integer in its range"):
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(checkpoint)), Parameter('horizon', value=121)])
    with pytest.raises(PredictorNodeError, match=r"'rate_hz' must be a double.*write 10\.0"):
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(checkpoint)), Parameter('rate_hz', value=10)])
    with pytest.raises(PredictorNodeError, match='late answer mode'):
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(checkpoint)),
            Parameter('late_answers', value='newest')])
    with pytest.raises(PredictorNodeError, match="start must be one of history, network") as err:
        PredictorNode(context=context, parameter_overrides=[
            Parameter('model_path', value=str(checkpoint)), Parameter('start', value='cv')])
    assert str(checkpoint) not in str(err.value)    # the parameter's error, not the model's


def test_main_exits_nonzero_without_a_model(tmp_path):
    env = dict(os.environ)  # carries the conftest's local-only ROS settings
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get('PYTHONPATH')]))
    missing = tmp_path / 'nothing.safetensors'
    proc = subprocess.run([sys.executable, '-m', 'hmp_ros_nodes.predictor_node', '--ros-args',
                           '-p', f'model_path:={missing}'], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert 'hmp_predictor: error' in proc.stderr and 'nothing.safetensors' in proc.stderr
