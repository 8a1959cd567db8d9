"""The robot in the loop: predictor_node in its own process plans a mobile base
around a recorded person (a shipped test-split walk, never trained on) while a
simulated robot in this process follows /robot/planned_path.

Real nodes, real DDS traffic, the shipped network."""

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from hmp_ros.bag_io import read_human_bag
from hmp_ros.kinematics import HumanModel
from hmp_ros.optim.experiments import crossing_robot_task
from hmp_ros.sample_bags import shipped_walking_bags
from hmp_ros.skeleton import KEY_POINT_INDEX
from msg_adapters.joint_state import array_to_joint_state
from msg_adapters.path import path_to_arrays
from msg_adapters.robot import StampedPose, pose_to_odometry, pose_to_pose_stamped

OFFSET_NS = 10**12          # stamps of the bag start at 0, an "unstamped" value
FRAME_NS = 1e9 / 30
RADIUS, SAFETY = 0.3, 0.2


class SimulatedRobot(Node):
    """Plays the person, follows the latest plan, reports odometry."""

    def __init__(self, context, recording, start, goal):
        super().__init__('hmp_test_robot', context=context)
        best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.states_pub = self.create_publisher(JointState, '/human/joint_states', best_effort)
        self.odom_pub = self.create_publisher(Odometry, '/odom', 10)
        self.goal_pub = self.create_publisher(PoseStamped, '/robot/goal', 10)
        self.lock = threading.Lock()
        self.plans, self.trajectories, self.diagnostics = [], [], []
        self.raw_trajectories, self.raw_diagnostics = [], []
        # Raw (serialised) messages, decoded after the run: decoding every
        # trajectory in Python while publishing would load this process enough
        # to slow the node under test on two cores.
        self.create_subscription(Path, '/robot/planned_path', self._keep(self.plans), 10)
        self.create_subscription(JointTrajectory, '/human/predicted_trajectory',
                                 self._keep(self.raw_trajectories), 100, raw=True)
        self.create_subscription(DiagnosticArray, '/diagnostics',
                                 self._keep(self.raw_diagnostics), 100, raw=True)
        self.recording = recording
        heading = float(np.arctan2(*(goal - start)[::-1]))
        self.pose = np.array([start[0], start[1], heading])
        self.goal = goal
        self.executed = []

    def _keep(self, into):
        def callback(msg):
            with self.lock:
                into.append((time.monotonic(), msg))
        return callback

    def odometry(self, frame='world'):
        pose = StampedPose(self.get_clock().now().nanoseconds, frame,
                           np.array([self.pose[0], self.pose[1], 0.0]), self.pose[2])
        self.odom_pub.publish(pose_to_odometry(Odometry, pose))

    def follow(self, stamp_ns):
        """Ideal tracking: the robot is where the latest plan puts it at this stamp."""
        with self.lock:
            latest = self.plans[-1][1] if self.plans else None
        if latest is not None:
            frame, stamps, positions, yaws = path_to_arrays(latest)
            k = int(np.clip(np.searchsorted(stamps, stamp_ns), 0, len(stamps) - 1))
            self.pose = np.array([positions[k, 0], positions[k, 1], yaws[k]])
        self.executed.append(self.pose.copy())


@pytest.fixture(scope='module')
def crossing_run():
    import rclpy

    recording = read_human_bag(shipped_walking_bags()[0])
    human = HumanModel.from_urdf_string(recording.urdf)
    truth = human.key_points(recording.states)
    frames = min(len(recording.states), 190)
    # The robot's straight line meets the person 2 s after planning starts.
    path = truth[30:150, KEY_POINT_INDEX['pelvis']]
    start, goal = crossing_robot_task(path, len(path), length=3.0)

    node = subprocess.Popen(
        [sys.executable, '-m', 'hmp_ros_nodes.predictor_node', '--ros-args',
         '-p', 'rate_hz:=30.0', '-p', 'plan_rate_hz:=10.0', '-p', 'plan_horizon:=60'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    robot = SimulatedRobot(context, recording, start, goal)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(robot)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        deadline = time.monotonic() + 60
        while robot.states_pub.get_subscription_count() < 1 or robot.odom_pub.get_subscription_count() < 1:
            assert node.poll() is None, node.stdout.read()
            assert time.monotonic() < deadline, 'the predictor never subscribed'
            time.sleep(0.1)
        time.sleep(1.0)
        robot.odometry(frame='odom')                     # wrong frame: rejected
        goal_pose = StampedPose(0, 'world', np.array([goal[0], goal[1], 0.0]), 0.0)
        published = []
        t0 = time.monotonic()
        for i in range(frames):
            if i % 10 == 0:
                robot.goal_pub.publish(pose_to_pose_stamped(PoseStamped, goal_pose))
            stamp = OFFSET_NS + int(recording.stamps_ns[i])
            robot.follow(stamp)
            robot.odometry()
            robot.states_pub.publish(array_to_joint_state(JointState, stamp, recording.states[i]))
            published.append(stamp)
            time.sleep(max(0.0, t0 + (i + 1) / 30 - time.monotonic()))
        time.sleep(1.5)
    finally:
        executor.shutdown()
        node.terminate()
        try:
            node.wait(timeout=10)
        except subprocess.TimeoutExpired:
            node.kill()
        robot.destroy_node()
        context.try_shutdown()
    from rclpy.serialization import deserialize_message
    robot.trajectories = [(t, deserialize_message(m, JointTrajectory)) for t, m in robot.raw_trajectories]
    robot.diagnostics = [(t, deserialize_message(m, DiagnosticArray)) for t, m in robot.raw_diagnostics]
    return robot, truth[:frames], np.array(published), start, goal


def test_plans_are_paths_in_the_fixed_frame_stamped_per_step(crossing_run):
    robot, _, published, _, _ = crossing_run
    plans = [m for _, m in robot.plans]
    assert len(plans) > 10
    for msg in plans:
        frame, stamps, positions, yaws = path_to_arrays(msg)
        assert frame == 'world' and len(stamps) == 61
        header = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert header == stamps[0] and header in set(published.tolist())
        np.testing.assert_allclose(np.diff(stamps), FRAME_NS, atol=1)
        assert np.all(np.isfinite(positions)) and np.all(np.isfinite(yaws))
    # Plans keep coming while the person and the robot are there: no gap of a
    # second (a controller's plan goes stale). Their rate is a speed figure of
    # the machine, measured by make demo and hmp bench, not asserted here (on a
    # 2-core AMD VM a run gave 2.8 Hz, on the Xeon above 5 Hz).
    times = np.array([t for t, _ in robot.plans])
    assert float(np.diff(times).max()) <= 1.0


def test_robot_yields_and_gets_closer_to_its_goal(crossing_run):
    robot, truth, _, start, goal = crossing_run
    executed = np.array(robot.executed)
    gaps = np.linalg.norm(truth[:, :, :2] - executed[:, None, :2], axis=-1).min(axis=1)
    assert gaps.min() > RADIUS + SAFETY
    assert np.linalg.norm(executed[-1, :2] - goal) < 0.5 * np.linalg.norm(start - goal)


def test_predictions_answer_most_frames_and_wrong_frames_are_counted(crossing_run):
    robot, _, published, _, _ = crossing_run
    answered = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in robot.trajectories}
    after_first_second = published[30:]
    # On this 2-core machine the harness (publishing, following the plan and
    # decoding every message in Python) shares the CPU with the node; the
    # probe figures without that load are in the README.
    assert len(answered & set(after_first_second.tolist())) >= 0.6 * len(after_first_second)
    plan_status = [s for _, d in robot.diagnostics for s in d.status
                   if s.name == 'hmp_predictor: robot plan']
    assert plan_status
    values = {kv.key: kv.value for kv in plan_status[-1].values}
    assert int(values['rejected_odom']) >= 1 and values['stopped'] == 'false'


def test_an_arm_gets_a_joint_trajectory_for_its_end_effector(context_arm):
    """robot_urdf an arm: state from /robot/joint_states, plan as its joint trajectory."""
    node, harness, executor = context_arm
    recording = read_human_bag(shipped_walking_bags()[1])
    names = list(node.planner.robot.joint_names)
    goal = node.planner.robot.positions(np.zeros(len(names)))[0] + np.array([0.25, 0.2, -0.3])
    goal_pose = StampedPose(0, 'world', goal, 0.0)
    for i in range(45):
        stamp = OFFSET_NS + int(recording.stamps_ns[i])
        harness.states_pub.publish(array_to_joint_state(JointState, stamp, recording.states[i]))
        harness.arm_pub.publish(array_to_joint_state(JointState, stamp, np.zeros(len(names)),
                                                     names=names))
        harness.goal_pub.publish(pose_to_pose_stamped(PoseStamped, goal_pose))
        for _ in range(3):
            executor.spin_once(timeout_sec=0.01)
    deadline = time.monotonic() + 10
    while not harness.plans and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert harness.plans, 'no plan for the arm'
    plan = harness.plans[-1]
    assert list(plan.joint_names) == names and len(plan.points) == 61
    q_end = np.array(plan.points[-1].positions)
    end = node.planner.robot.positions(q_end)[0]
    assert np.linalg.norm(end - goal) < 0.5 * np.linalg.norm(goal - node.planner.robot.positions(
        np.zeros(len(names)))[0])


@pytest.fixture
def context_arm():
    import rclpy
    from rclpy.parameter import Parameter

    from hmp_ros.resources import config_path
    from hmp_ros_nodes.predictor_node import PredictorNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = PredictorNode(context=ctx, parameter_overrides=[
        Parameter('robot_urdf', value=str(config_path('robot_arm.urdf'))),
        Parameter('robot_frame', value='ee'), Parameter('rate_hz', value=30.0)])
    harness = Node('hmp_test_arm', context=ctx)
    harness.states_pub = harness.create_publisher(JointState, '/human/joint_states', 50)
    harness.arm_pub = harness.create_publisher(JointState, '/robot/joint_states', 50)
    harness.goal_pub = harness.create_publisher(PoseStamped, '/robot/goal', 10)
    harness.plans = []
    harness.create_subscription(JointTrajectory, '/robot/planned_trajectory',
                                harness.plans.append, 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(harness)
    yield node, harness, executor
    executor.shutdown()
    node.destroy_node()
    harness.destroy_node()
    ctx.try_shutdown()


def test_a_failed_solve_publishes_a_stopping_plan(tmp_path):
    """The solve's guard trips (the robot starts inside an obstacle whose potential
    overflows): the node publishes a plan that holds the robot where it is."""
    import rclpy
    import yaml
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import MarkerArray

    from hmp_ros.resources import config_path
    from hmp_ros.scene.primitives import Scene, Sphere
    from hmp_ros_nodes.predictor_node import PredictorNode
    from msg_adapters.markers import markers_from_scene

    settings = yaml.safe_load(config_path('optimization.yaml').read_text())
    settings['alpha'] = 2000.0
    (tmp_path / 'opt.yaml').write_text(yaml.safe_dump(settings))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = PredictorNode(context=ctx, parameter_overrides=[
        Parameter('config', value=str(tmp_path / 'opt.yaml')), Parameter('rate_hz', value=30.0)])
    harness = Node('hmp_test_stop', context=ctx)
    states_pub = harness.create_publisher(JointState, '/human/joint_states', 50)
    odom_pub = harness.create_publisher(Odometry, '/odom', 10)
    goal_pub = harness.create_publisher(PoseStamped, '/robot/goal', 10)
    obstacles_pub = harness.create_publisher(MarkerArray, '/scene/obstacles', 10)
    plans, diagnostics = [], []
    harness.create_subscription(Path, '/robot/planned_path', plans.append, 10)
    harness.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(harness)
    try:
        recording = read_human_bag(shipped_walking_bags()[2])
        robot_xy = np.array([0.5, 1.5])
        obstacles_pub.publish(markers_from_scene(
            Scene([Sphere([*robot_xy, 0.6], 1.0, name='ball')], frame_id='world'), MarkerArray))
        for i in range(45):
            stamp = OFFSET_NS + int(recording.stamps_ns[i])
            states_pub.publish(array_to_joint_state(JointState, stamp, recording.states[i]))
            now = harness.get_clock().now().nanoseconds
            odom_pub.publish(pose_to_odometry(Odometry, StampedPose(
                now, 'world', np.array([*robot_xy, 0.0]), 0.0)))
            goal_pub.publish(pose_to_pose_stamped(PoseStamped, StampedPose(
                0, 'world', np.array([4.0, 1.5, 0.0]), 0.0)))
            for _ in range(3):
                executor.spin_once(timeout_sec=0.01)
        def plan_statuses():
            return [{kv.key: kv.value for kv in s.values} | {'message': s.message}
                    for d in diagnostics for s in d.status
                    if s.name == 'hmp_predictor: robot plan']

        deadline = time.monotonic() + 10
        # the plan, and the diagnostics published with it (they may arrive later)
        while time.monotonic() < deadline and not (
                plans and any('stopped' in v for v in plan_statuses())):
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        harness.destroy_node()
        ctx.try_shutdown()
    assert plans, 'no plan published'
    _, _, positions, _ = path_to_arrays(plans[-1])
    np.testing.assert_allclose(positions[:, :2], np.repeat(robot_xy[None], len(positions), 0),
                               atol=1e-9)
    values = [v for v in plan_statuses() if 'stopped' in v][-1]
    assert values['stopped'] == 'true' and int(values['stops']) >= 1
    assert values['message'].startswith('stopping')
