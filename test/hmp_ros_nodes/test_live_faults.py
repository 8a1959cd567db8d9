"""The faults of a real robot, against a live predictor_node in a process of its own.

A probe in this process plays a shipped test-split walk (never trained on) as
a tracker would, with the shipped network, and breaks things: a 1 kHz burst of
malformed messages and a silent gap, a publisher killed and restarted, a new
person, a robot goal and an obstacle that arrive, move and are cleared, and
the predictor's own restart. Every fault is counted in /diagnostics.
"""

import signal
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from hmp_ros.bag_io import read_human_bag
from hmp_ros.evaluation.methods import default_model_path
from hmp_ros.kinematics import HumanModel
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.online import OnlinePredictor
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.sample_bags import shipped_walking_bags
from hmp_ros_nodes.harness import (NodeProcess, Probe, latest_diagnostics,
                                   malformed_joint_states, run_probe_context,
                                   trajectory_positions, trajectory_stamp_ns)
from msg_adapters.path import path_to_arrays
from msg_adapters.robot import StampedPose, pose_to_odometry, pose_to_pose_stamped

PREDICTOR = 'hmp_ros_nodes.predictor_node'
RESUME_S = 2.0          # predictions again within this long of the first valid frame


@pytest.fixture(scope='module')
def walk():
    recording = read_human_bag(shipped_walking_bags()[0])
    return recording.states


@pytest.fixture
def probe():
    context = run_probe_context()
    node = Probe(context).spin_in_background()
    yield node
    node.shutdown()
    context.try_shutdown()


@pytest.fixture
def predictor():
    started = []

    def start(**params):
        node = NodeProcess(PREDICTOR, dict({'plan': False, 'rate_hz': 10.0}, **params)).start()
        started.append(node)
        return node
    yield start
    for node in started:
        node.stop()


def _assert_sane(trajectories):
    for r in trajectories:
        values = trajectory_positions(r.msg)
        assert np.isfinite(values).all() and np.abs(values).max() < 1e3


def _first_after(received, since_ns, stamp_at_least=0):
    for r in received:
        if r.monotonic_ns >= since_ns and trajectory_stamp_ns(r.msg) >= stamp_at_least:
            return r
    return None


def test_burst_of_malformed_messages_then_a_gap_then_correct_predictions(walk, probe, predictor):
    node = predictor()
    probe.wait_for_predictor(node)
    rng = np.random.default_rng(0)
    burst = malformed_joint_states(1000, walk, rng, time.time_ns())
    t0 = time.monotonic()
    # About 500 Hz, 17 times a tracker's rate: at 1 kHz a slower CPU's node
    # could not take every message off the middleware's queue, and the count
    # below would measure the machine, not the checks.
    for i, msg in enumerate(burst):
        probe.states_pub.publish(msg)
        time.sleep(max(0.0, t0 + (i + 1) / 500 - time.monotonic()))
    time.sleep(3.0)                                      # the tracker goes silent
    sent = probe.play(walk[:120])
    time.sleep(1.0)
    assert node.alive(), node.output
    trajectories = probe.received('trajectory')
    _assert_sane(trajectories)

    first_valid_stamp, first_valid_at = sent[0]
    first = _first_after(trajectories, first_valid_at, first_valid_stamp)
    assert first is not None, 'no prediction after valid data resumed'
    assert (first.monotonic_ns - first_valid_at) / 1e9 <= RESUME_S
    # After valid data resumed, the node answers (almost) every cycle at 10 Hz.
    answered = {trajectory_stamp_ns(r.msg) for r in trajectories
                if trajectory_stamp_ns(r.msg) >= first_valid_stamp}
    assert len(answered) >= 0.8 * (sent[-1][1] - first.monotonic_ns) / 1e9 * 10

    # Correct: the same as a fresh core given only the valid frames.
    reference = OnlinePredictor(MotionPredictor.from_checkpoint(default_model_path()),
                                HumanModel.default(), 30, OptimizationConfig.default(), False)
    by_stamp = {trajectory_stamp_ns(r.msg): trajectory_positions(r.msg) for r in trajectories}
    compared = 0
    for stamp, state in zip((s for s, _ in sent), walk[:120]):
        reference.add(stamp, state)
        if stamp in by_stamp and reference.ready():
            np.testing.assert_allclose(by_stamp[stamp], reference.step().states_urdf, atol=2e-3)
            compared += 1
    assert compared >= 10

    diag = latest_diagnostics(probe)
    # Nine in ten of the burst fail at the adapter or the frame check (the tenth, a
    # 1 km jump, at the speed check). At 500 Hz the middleware's queue (100 deep, a
    # cycle's worth) may still drop a few before the node sees them.
    assert int(diag['invalid_messages']) + int(diag['rejected_joint_states']) >= 850


def test_publisher_killed_and_restarted(probe, predictor, tmp_path):
    node = predictor()
    probe.wait_for_predictor(node)
    bag = str(shipped_walking_bags()[0])
    player = NodeProcess('hmp_ros_nodes.bag_player', {'bag': bag, 'loop': True}).start()
    try:
        time.sleep(6.0)
        before = probe.count('trajectory')
        assert before > 10, player.output
        player.stop(signal.SIGKILL)
        time.sleep(2.0)
        killed_at = time.monotonic_ns()
        player = NodeProcess('hmp_ros_nodes.bag_player', {'bag': bag, 'loop': True}).start()
        deadline = time.monotonic() + 30
        while True:    # the restarted player starts its stamps from the beginning again
            resumed = [r for r in probe.received('trajectory', killed_at)]
            if resumed or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert resumed, 'no prediction after the player was restarted'
        time.sleep(1.0)
    finally:
        player.stop()
    assert node.alive(), node.output
    _assert_sane(probe.received('trajectory'))
    diag = latest_diagnostics(probe)
    assert int(diag['history_resets']) >= 1           # the stamps went back to the start


def _scaled_model(factor: float, name: str) -> HumanModel:
    base = HumanModel.default()
    return HumanModel({j: factor * np.asarray(o) for j, o in base.offsets.items()}, name=name)


def test_a_new_person_mid_stream(walk, probe, predictor):
    node = predictor(rate_hz=15.0)
    probe.wait_for_predictor(node)
    people = [_scaled_model(1.0, 'person_a'), _scaled_model(1.25, 'person_b')]
    models = []
    start = time.time_ns()
    for k, person in enumerate(people):
        probe.description_pub.publish(String(data=person.to_urdf()))
        time.sleep(0.5)
        since = time.monotonic_ns()
        probe.play(walk[60 * k:60 * k + 75], start_ns=start + k * 3_000_000_000)
        time.sleep(0.5)
        diag = latest_diagnostics(probe)
        models.append(diag['human_model'])
        assert int(diag['human_model_changes']) == k + 1
        assert probe.received('trajectory', since), f'no predictions for {person.name}'
    assert models == ['person_a', 'person_b']
    assert node.alive(), node.output


def _marker(action: int, x: float = 0.0) -> MarkerArray:
    marker = Marker()
    marker.header.frame_id = 'world'
    marker.ns, marker.id = 'fault_test', 1
    marker.type, marker.action = Marker.CUBE, action
    marker.pose.position.x, marker.pose.position.z = x, 1.0
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = 0.4
    return MarkerArray(markers=[marker])


def test_robot_goal_and_obstacle_arrive_move_and_are_cleared(walk, probe, predictor):
    node = predictor(plan=True, plan_rate_hz=5.0, rate_hz=5.0, optimise=True)
    probe.wait_for_predictor(node)
    walk = np.concatenate((walk, walk[::-1]))      # there and back: long enough for 3 phases
    base = walk[0, :2]
    robot = StampedPose(0, 'world', np.array([base[0] + 3.0, base[1] + 3.0, 0.0]), 0.0)
    goals = [np.array([base[0] + 3.0, base[1] - 3.0]), np.array([base[0] + 6.0, base[1] + 3.0])]
    phases = []

    def run(seconds, frames, goal=None, obstacle=None, before=None):
        since = time.monotonic_ns()
        if before is not None:
            before()
        t0 = time.monotonic()
        for i, state in enumerate(frames):
            if time.monotonic() - t0 > seconds:
                break
            robot_now = StampedPose(probe.get_clock().now().nanoseconds, 'world',
                                    robot.position, robot.yaw)
            probe.odom_pub.publish(pose_to_odometry(Odometry, robot_now))
            if goal is not None and i % 10 == 0:
                probe.robot_goal_pub.publish(pose_to_pose_stamped(
                    PoseStamped, StampedPose(0, 'world', np.array([*goal, 0.0]), 0.0)))
            if obstacle is not None and i == 0:
                probe.obstacles_pub.publish(obstacle)
            probe.publish_state(time.time_ns(), state)
            time.sleep(max(0.0, t0 + (i + 1) / 30 - time.monotonic()))
        time.sleep(0.4)
        phases.append((probe.received('plan', since), latest_diagnostics(probe),
                       latest_diagnostics(probe, 'hmp_predictor: robot plan')))

    run(3.0, walk[:90], goal=goals[0], obstacle=_marker(Marker.ADD, base[0] + 1.0))
    run(3.0, walk[90:180], goal=goals[1], obstacle=_marker(Marker.ADD, base[0] + 1.5))
    clear = PoseStamped()
    clear.header.frame_id = 'world'
    clear.pose.position.x = clear.pose.position.y = clear.pose.position.z = float('nan')
    run(2.0, walk[180:270], obstacle=_marker(Marker.DELETEALL),
        before=lambda: probe.robot_goal_pub.publish(clear))
    assert node.alive(), node.output

    (plans1, diag1, plan1), (plans2, diag2, plan2), (plans3, diag3, plan3) = phases
    assert plans1 and plans2, 'no plans while a robot goal was set'
    end1 = path_to_arrays(plans1[-1].msg)[2][-1, :2]
    end2 = path_to_arrays(plans2[-1].msg)[2][-1, :2]
    # Each plan heads for the goal of its phase.
    assert np.linalg.norm(end1 - goals[0]) < np.linalg.norm(end1 - goals[1])
    assert np.linalg.norm(end2 - goals[1]) < np.linalg.norm(end2 - goals[0])
    assert int(plan2["robot_goals"]) == 2 and plan3["has_goal"] == "false", (plan3, node.output[-3000:])
    assert int(plan3['robot_goal_clears']) == 1
    # Cleared: a stopping plan (every pose where the robot is), then no more plans.
    held = [np.abs(path_to_arrays(p.msg)[2][:, :2] - robot.position[:2]).max() < 1e-6
            for p in plans3]
    assert any(held), 'no stopping plan after the goal was cleared'
    assert held.index(True) == len(held) - 1
    assert [d['obstacles'] for d in (diag1, diag2, diag3)] == ['1', '1', '0']
    assert int(diag3['scene_updates']) == 3


def test_the_predictor_restarts_while_the_player_keeps_publishing(probe, predictor):
    bag = str(shipped_walking_bags()[0])
    player = NodeProcess('hmp_ros_nodes.bag_player', {'bag': bag, 'loop': True}).start()
    try:
        first = predictor()
        probe.wait_for_predictor(first)
        time.sleep(3.0)
        started = latest_diagnostics(probe)['started_ns']
        first.stop(signal.SIGKILL)
        second = predictor()
        # The new node is up when its diagnostics (every cycle) carry a new start time
        # (the killed one's DDS participant may linger, so matching says nothing).
        deadline = time.monotonic() + 60
        while (latest_diagnostics(probe) or {}).get('started_ns') == started:
            assert second.alive() and time.monotonic() < deadline, second.output
            time.sleep(0.05)
        up = time.monotonic_ns()
        deadline = time.monotonic() + 10
        while not probe.received('trajectory', up) and time.monotonic() < deadline:
            time.sleep(0.05)
        resumed = probe.received('trajectory', up)
        assert resumed, second.output
        # A second of history, then predictions.
        assert (resumed[0].monotonic_ns - up) / 1e9 <= 1.0 + RESUME_S
        assert second.alive(), second.output
    finally:
        player.stop()
