"""``hmp_predictor``: online human motion prediction and robot planning on ROS 2 topics.

    ros2 run hmp_ros predictor_node --ros-args -p horizon:=30 -p optimise:=true

Subscribes ``/human/joint_states`` (the observed 66-D state; sensor-data QoS,
so reliable and best-effort publishers are both heard), the subject's
``/human/robot_description`` (transient local; rebuilds the kinematics),
``/human/goal`` and ``/scene/obstacles`` (optional, for the delta
optimisation), and for the robot ``/odom`` (nav_msgs/Odometry) and
``/robot/goal`` (geometry_msgs/PoseStamped); for a robot other than the
planar base (an arm, ``robot_urdf`` and ``robot_frame`` its end effector),
its state comes from ``/robot/joint_states`` instead of ``/odom``. Everything must be in
``fixed_frame``; other frames are rejected with a throttled warning and a
count in ``/diagnostics``.

At ``rate_hz`` it publishes the person's predicted future on
``/human/predicted_trajectory`` (JointTrajectory; when optimised, or bent
by a carried delta, the network's own prediction also on
``/human/network_trajectory``), its key
points on ``/human/predicted_key_points`` and its base on
``/human/predicted_path`` (nav_msgs/Path). At ``plan_rate_hz``, whenever a
robot goal and a fresh robot state (received within ``odom_timeout``) are
there, it optimises the person's delta and the robot's trajectory jointly and
publishes ``/robot/planned_path`` (nav_msgs/Path, one pose per predicted step
stamped at its time, the first the robot's current pose),
``/robot/planned_trajectory`` (JointTrajectory of the robot's joints),
footprint markers on ``/robot/plan_markers`` and the jointly predicted person.
A solve that falls back gives a stopping plan (the robot stays where it is),
flagged in ``/diagnostics`` with the plan's predicted clearance.

Prediction and planning are timer cycles of their own, off the
subscriptions (which only buffer), each on the newest data (no backlog;
the prediction cycles missed while a cycle ran late, one frame per
1 / rate_hz, are answered with the part of the newest prediction in their
horizon, ``late_answers`` ``continued``, or each from its own history in one
batched pass of the network, ``own_history``; :mod:`hmp_ros.late_answers`); torch uses
``threads`` intra-op threads (1 by default: a robot's computer runs other
processes, and one thread per solve keeps the cycle time steady under load). The logic is :class:`hmp_ros.online.OnlinePredictor`
and :class:`hmp_ros.robot_plan.JointPlanner`; this node converts messages and
never dies of a bad input message.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time
from pathlib import Path
from typing import List, Optional

import numpy as np

import torch
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from nav_msgs.msg import Odometry, Path as PathMsg
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from hmp_ros.bag_io import FRAME_ID, JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC
from hmp_ros.kinematics import HumanModel
from hmp_ros.limits import MAX_BASE_POSITION
from hmp_ros.model.history_start import start_named
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.online import DEFAULT_HORIZON, MAX_HORIZON, OnlinePredictor, Prediction
from hmp_ros.optim.config import SOLVER_METHODS, OptimizationConfig
from hmp_ros.robot_plan import (DEFAULT_PLAN_HORIZON, DEFAULT_STATE_TIMEOUT, JointPlanner,
                                PlannerNotReady, RobotPlan)
from hmp_ros.skeleton import KEY_POINTS, STATE_NAMES
from msg_adapters.footprint import footprint_markers
from msg_adapters.joint_state import joint_state_to_array
from msg_adapters.markers import MarkerScene
from msg_adapters.path import poses_to_path
from msg_adapters.robot import FrameMismatchError, check_frame, odometry_to_pose, pose_stamped_to_pose
from msg_adapters.time import ns_to_stamp_fields
from msg_adapters.trajectory import arrays_to_joint_trajectory

from .entry import run_node
from .priority import current_nice, set_process_nice

GOAL_TOPIC = '/human/goal'
OBSTACLES_TOPIC = '/scene/obstacles'
TRAJECTORY_TOPIC = '/human/predicted_trajectory'
KEY_POINTS_TOPIC = '/human/predicted_key_points'
NETWORK_TOPIC = '/human/network_trajectory'
HUMAN_PATH_TOPIC = '/human/predicted_path'
ODOM_TOPIC = '/odom'
ROBOT_JOINT_STATES_TOPIC = '/robot/joint_states'
ROBOT_GOAL_TOPIC = '/robot/goal'
PLAN_PATH_TOPIC = '/robot/planned_path'
PLAN_TRAJECTORY_TOPIC = '/robot/planned_trajectory'
PLAN_MARKERS_TOPIC = '/robot/plan_markers'
DIAGNOSTICS_TOPIC = '/diagnostics'
# Share of a planning cycle the plan (the network's prediction and the solves)
# and the work before it may use (see PredictorNode._plan_budget), and the least
# share left to the plan. The rest of the period is the person's prediction
# cycles': at 10 Hz and 30 Hz, 45 ms of every 100 leaves two of them room.
PLAN_SHARE = 0.45
PLAN_MIN_SHARE = 0.25
# Messages of one subscription taken per cycle at most (see PredictorNode._drain).
DRAIN_MOST = 500
KEY_POINTS_NS = 'hmp_predicted_key_points'
LOG_THROTTLE_S = 5.0
# Share of a prediction cycle the solver may use when the config sets no wall time.
SOLVE_SHARE = 0.5
# Niceness of the node's threads (hmp_ros_nodes/priority.py): about three times
# the CPU share of a background process at 0, still below real-time threads.
DEFAULT_NICE = -5
# s: what a preparation phase (one batched forward and backward pass) is assumed to
# take until one has been measured.
PREPARATION_ESTIMATE_S = 0.03
# s: the same for the preparation after a deferred cold start, which also takes
# the solve's first step (a linearisation and its trial batch).
STEPPING_PREPARATION_ESTIMATE_S = 0.045


class PredictorNodeError(RuntimeError):
    """The node cannot start (bad parameters, model or config)."""


def _default_model() -> str:
    from hmp_ros.evaluation.methods import default_model_path

    path = default_model_path()
    return '' if path is None else str(path)


def _default_robot() -> str:
    from hmp_ros.resources import config_path

    try:
        return str(config_path('robot_mobile_base.urdf'))
    except FileNotFoundError:
        return ''


def _default_config() -> str:
    from hmp_ros.resources import config_path

    try:
        return str(config_path('optimization.yaml'))
    except FileNotFoundError:
        return ''


def _stamp(stamp_ns: int) -> Time:
    return Time(**ns_to_stamp_fields(stamp_ns))


def _duration(ns: int) -> Duration:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


def _color(i: int) -> ColorRGBA:
    hue = i / len(KEY_POINTS)
    r, g, b = (0.5 + 0.5 * math.cos(2 * math.pi * (hue + k / 3)) for k in range(3))
    return ColorRGBA(r=r, g=g, b=b, a=0.9)


class PredictorNode(Node):
    """Predicts the observed human's next ``horizon`` frames at ``rate_hz``."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('hmp_predictor', **node_kwargs)
        self._declare('model_path', _default_model(), ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Motion network checkpoint (.safetensors); default: the shipped model.',
            read_only=True))
        self._declare('horizon', DEFAULT_HORIZON, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description='Predicted frames at the model rate (30 = 1 s at 30 Hz).',
            integer_range=[IntegerRange(from_value=1, to_value=MAX_HORIZON, step=1)],
            read_only=True))
        self._declare('rate_hz', 10.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Predictions per second (a cycle is skipped when no new state came).',
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=200.0, step=0.0)],
            read_only=True))
        self._declare('optimise', False, ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL,
            description='Bend predictions toward /human/goal and away from /scene/obstacles.',
            read_only=True))
        self._declare('goal_key_point', 'rWrist', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description=f'Key point that /human/goal is for: one of {", ".join(KEY_POINTS)}.',
            read_only=True))
        self._declare('config', _default_config(), ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Optimisation settings (YAML); empty: built-in defaults.',
            read_only=True))
        self._declare('solve_time_budget', 0.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Seconds per solve; 0: the config\'s solver.wall_time, or half a '
                        'cycle if that is null.',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0, step=0.0)],
            read_only=True))
        self._declare('device', 'cpu', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description="Torch device of the network ('cpu', 'cuda', 'cuda:1', ...).",
            read_only=True))
        self._declare('start', 'history', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description="How each prediction starts: 'history' (the last observed velocity "
                        "and acceleration while the stream is clean, the network's own first "
                        "step when it jitters; hmp_ros/model/history_start.py) or 'network' "
                        "(always the network's own first step).",
            read_only=True))
        self._declare('fixed_frame', FRAME_ID, ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Frame of every input and output (on a robot usually map or odom).',
            read_only=True))
        self._declare('plan', True, ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL,
            description='Plan the robot when /robot/goal and /odom are there.',
            read_only=True))
        self._declare('plan_rate_hz', 10.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Robot plans per second.',
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=100.0, step=0.0)],
            read_only=True))
        self._declare('plan_horizon', DEFAULT_PLAN_HORIZON, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description='Planned steps at the model rate (60 = 2 s at 30 Hz).',
            integer_range=[IntegerRange(from_value=2, to_value=240, step=1)],
            read_only=True))
        self._declare('robot_urdf', _default_robot(), ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Robot URDF (file); default: the planar mobile base of config/.',
            read_only=True))
        self._declare('robot_frame', '', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Robot frame the goal is for; empty: the URDF\'s first collision link.',
            read_only=True))
        self._declare('odom_timeout', DEFAULT_STATE_TIMEOUT, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Seconds after which the last /odom is too old to plan from.',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=10.0, step=0.0)],
            read_only=True))
        self._declare('solver', 'gauss_newton', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description=f'Optimiser: one of {", ".join(SOLVER_METHODS)} (lbfgs: the reference).',
            read_only=True))
        self._declare('late_answers', 'continued', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='How frames a cycle missed are answered: continued (the part of the '
                        'newest prediction in their horizon, its first point after the '
                        'observed frames; no cost) or own_history (each from its own history '
                        'in the cycle\'s passes: about a third of a pass per frame).',
            read_only=True))
        self._declare('threads', 1, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description='Torch intra-op threads (1: steady cycle times beside other processes).',
            integer_range=[IntegerRange(from_value=1, to_value=64, step=1)],
            read_only=True))
        self._declare('nice', DEFAULT_NICE, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description='Niceness set for all the node\'s threads at start-up (needs root or '
                        'CAP_SYS_NICE below 0; kept at 0 otherwise, and a niceness the process '
                        'was started at is kept): background processes then yield the CPU to '
                        'the prediction cycle. 0 leaves it alone.',
            integer_range=[IntegerRange(from_value=-20, to_value=19, step=1)],
            read_only=True))

        param = lambda name: self.get_parameter(name).value  # noqa: E731
        self.get_logger().info(f'CPU priority: {set_process_nice(int(param("nice")))}')
        model_path = param('model_path')
        if not model_path:
            raise PredictorNodeError('no model: no checkpoint is shipped yet; set '
                                     "'model_path' (--ros-args -p model_path:=PATH)")
        if not Path(model_path).is_file():
            raise PredictorNodeError(f'model_path {model_path}: not found')
        try:
            # Before the model: its errors name the checkpoint, this one the parameter.
            start = start_named(param('start'))
        except ValueError as err:
            raise PredictorNodeError(str(err)) from err
        try:
            predictor = MotionPredictor.from_checkpoint(model_path, device=param('device'),
                                                        start=start)
        except (ValueError, RuntimeError, OSError) as err:
            text = str(err)
            raise PredictorNodeError(text if model_path in text
                                     else f'cannot load model {model_path}: {text}') from err
        rate_hz = float(param('rate_hz'))
        self.threads = int(param('threads'))
        self._thread_state = threading.local()
        self._use_threads()
        self.fixed_frame = str(param('fixed_frame'))
        if not self.fixed_frame:
            raise PredictorNodeError("'fixed_frame' must not be empty")
        config = self._load_config(param('config'))
        solver = str(param('solver'))
        if solver not in SOLVER_METHODS:
            raise PredictorNodeError(f"'solver' must be one of {SOLVER_METHODS}, got {solver!r}")
        config = config.with_solver(method=solver)
        budget = float(param('solve_time_budget'))
        if budget > 0:
            config = config.with_solver(wall_time=budget)
        elif config.solver.wall_time is None:
            config = config.with_solver(wall_time=SOLVE_SHARE / rate_hz)
        try:
            self._online = OnlinePredictor(predictor, HumanModel.default(), int(param('horizon')),
                                           config, bool(param('optimise')),
                                           str(param('goal_key_point')),
                                           late_answer_mode=str(param('late_answers')))
        except ValueError as err:
            raise PredictorNodeError(str(err)) from err
        if self._online.optimise:
            self._online.warm_up()
        self.plan_rate_hz = float(param('plan_rate_hz'))
        self._planner: Optional[JointPlanner] = None
        if bool(param('plan')):
            self._planner = self._make_planner(param('robot_urdf'), param('robot_frame'),
                                               config, int(param('plan_horizon')),
                                               float(param('odom_timeout')))

        self.model_path = model_path
        self.preparations = 0            # solver preparation phases run between cycles
        self.preparations_skipped = 0    # due, but no time left in the tick
        # Measured per kind: a stepping preparation must not make the plain ones
        # look too long for the tick (a skipped one is never measured again).
        self._preparation_s = {False: PREPARATION_ESTIMATE_S,
                               True: STEPPING_PREPARATION_ESTIMATE_S}
        self.invalid_messages = 0
        self.errors = 0
        self.predictions = 0
        self._last_predicted: Optional[int] = None
        self.last_prediction: Optional[Prediction] = None
        self.last_plan: Optional[RobotPlan] = None
        self.plans = 0
        self.plan_errors = 0
        self.cycles = 0
        self.cycle_overruns = 0          # compute ticks longer than the tick period
        self.last_cycle_s = 0.0
        # A tick is a plan or a prediction cycle: at the faster of the two rates with
        # a planner, at rate_hz without one (its preparation phases then get the room).
        tick_hz = max(rate_hz, self.plan_rate_hz) if self._planner is not None else rate_hz
        self._tick_period_s = 1.0 / tick_hz
        self._predict_period_ns = int(1e9 / rate_hz)
        # With rate_hz below plan_rate_hz some ticks are for plans only: a prediction
        # cycle runs when one is due, within half a tick of the timer's jitter.
        self._next_predict_ns = 0
        self._tick_slack_ns = int(0.5e9 * self._tick_period_s)
        self.rejected = {'joint_states': 0, 'odom': 0, 'robot_goal': 0, 'goal': 0}
        self.invalid_robot_messages = 0
        self.human_model_changes = 0
        self._default_model_warned = False
        self.robot_goals = 0          # goal changes (re-sent identical goals not counted)
        self.robot_goal_clears = 0
        self.scene_updates = 0
        self.started_ns = self.get_clock().now().nanoseconds
        self._plan_status = 'no plan yet'
        self._scene = MarkerScene(frame_id=self.fixed_frame)

        # Best effort (as sensor data): hears best-effort trackers and reliable
        # publishers alike. The queue is deep enough for a second of frames at
        # 100 Hz, so that frames arriving during a long cycle are buffered (cheap)
        # rather than lost; the compute cycles still take only the newest.
        skeleton_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                                  durability=qos_profile_sensor_data.durability,
                                  history=qos_profile_sensor_data.history)
        states_sub = self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_joint_state, skeleton_qos)
        self.create_subscription(
            String, ROBOT_DESCRIPTION_TOPIC, self._on_description,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        goal_sub = self.create_subscription(PointStamped, GOAL_TOPIC, self._on_goal, 10)
        self.create_subscription(MarkerArray, OBSTACLES_TOPIC, self._on_obstacles, 10)
        # The planar base's state comes from odometry, any other robot's (an arm)
        # from its joint states.
        if self._planner is None or self._planner.planar:
            robot_state_sub = self.create_subscription(Odometry, ODOM_TOPIC, self._on_odom,
                                                       skeleton_qos)
        else:
            robot_state_sub = self.create_subscription(
                JointState, ROBOT_JOINT_STATES_TOPIC, self._on_robot_joint_state, skeleton_qos)
        robot_goal_sub = self.create_subscription(PoseStamped, ROBOT_GOAL_TOPIC,
                                                  self._on_robot_goal, 10)
        # Emptied at the start of every compute cycle (see _drain).
        self._drained = [states_sub, robot_state_sub, goal_sub, robot_goal_sub]
        self._trajectory_pub = self.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, 10)
        self._network_pub = self.create_publisher(JointTrajectory, NETWORK_TOPIC, 10)
        self._markers_pub = self.create_publisher(MarkerArray, KEY_POINTS_TOPIC, 10)
        self._human_path_pub = self.create_publisher(PathMsg, HUMAN_PATH_TOPIC, 10)
        self._plan_path_pub = self.create_publisher(PathMsg, PLAN_PATH_TOPIC, 10)
        self._plan_trajectory_pub = self.create_publisher(JointTrajectory, PLAN_TRAJECTORY_TOPIC, 10)
        self._plan_markers_pub = self.create_publisher(MarkerArray, PLAN_MARKERS_TOPIC, 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        # One compute timer: each tick is a planning cycle when a plan is due (and
        # possible), else a prediction cycle. Two timers (or threads) would
        # compete for the CPU: memory-bound and holding the GIL between small
        # torch ops, they slow each other down more than they gain.
        self._next_plan_ns = 0
        self._plan_period_ns = int(1e9 / self.plan_rate_hz)
        self._timer = self.create_timer(self._tick_period_s, self._on_timer)
        self.get_logger().info(
            f'predicting {self._online.horizon} frames at {predictor.rate:g} Hz every '
            f'{1 / rate_hz:.3g} s with {model_path}'
            + (f' (optimising, {config.solver.wall_time:.3g} s per solve)'
               if self._online.optimise else ''))

    def _declare(self, name: str, default, descriptor: ParameterDescriptor) -> None:
        """declare_parameter, with a wrong type or an out-of-range value as one line."""
        try:
            self.declare_parameter(name, default, descriptor)
        except ParameterException as err:
            given = getattr(self, '_parameter_overrides', {}).get(name)  # rclpy's, private
            value = None if given is None else given.value
            hint = ''
            if (descriptor.type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int)
                    and not isinstance(value, bool)):
                hint = f' (write {float(value)!r})'
            wanted = {ParameterType.PARAMETER_DOUBLE: 'a double',
                      ParameterType.PARAMETER_INTEGER: 'an integer',
                      ParameterType.PARAMETER_BOOL: 'a bool',
                      ParameterType.PARAMETER_STRING: 'a string'}.get(descriptor.type, 'valid')
            detail = ' '.join(str(err).split())
            raise PredictorNodeError(f'parameter {name!r} must be {wanted} in its range, got '
                                     f'{value!r}{hint}: {detail}') from None

    @property
    def online(self) -> OnlinePredictor:
        return self._online

    @property
    def planner(self) -> Optional[JointPlanner]:
        return self._planner

    def _make_planner(self, urdf: str, frame: str, config: OptimizationConfig, horizon: int,
                      timeout: float) -> JointPlanner:
        from hmp_ros.robot.model import RobotModel

        if not urdf:
            raise PredictorNodeError("no robot URDF: set 'robot_urdf' (or -p plan:=false)")
        try:
            robot = RobotModel.from_urdf(urdf, [frame] if frame else None)
            planner = JointPlanner(self._online, robot, config, horizon, frame or None, timeout)
        except (ValueError, FileNotFoundError, ImportError) as err:
            raise PredictorNodeError(f'robot {urdf}: {err}') from err
        return planner

    def _use_threads(self) -> None:
        """torch's intra-op thread count is per calling thread (OpenMP): set it in
        every executor thread that computes, once."""
        if not getattr(self._thread_state, 'set', False):
            torch.set_num_threads(self.threads)
            self._thread_state.set = True

    def _reject(self, what: str, err: Exception) -> None:
        self.rejected[what] += 1
        self.get_logger().warning(f'{what} rejected ({self.rejected[what]} so far): {err}',
                                  throttle_duration_sec=LOG_THROTTLE_S)

    def _load_config(self, path: str) -> OptimizationConfig:
        if not path:
            return OptimizationConfig.default()
        try:
            return OptimizationConfig.from_yaml(path)
        except ValueError as err:  # ConfigError, including unreadable files
            raise PredictorNodeError(str(err)) from err

    # ------------------------------------------------------------ callbacks
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            check_frame(msg.header.frame_id, self.fixed_frame, 'JointState')
        except FrameMismatchError as err:
            self._reject('joint_states', err)
            return
        try:
            stamp_ns, positions = joint_state_to_array(msg)
            if stamp_ns == 0:
                raise ValueError('header.stamp is zero (unstamped state)')
            if not self._online.add(stamp_ns, positions):
                stats = self._online.stats()
                self.get_logger().warning(
                    f'dropped a JointState stamped {stamp_ns} ns: {self._online.last_drop()} '
                    f"({stats['duplicates']} duplicates, {stats['out_of_order']} out of order, "
                    f"{stats['too_fast']} too fast so far)", throttle_duration_sec=LOG_THROTTLE_S)
        except (ValueError, TypeError, AttributeError) as err:
            self.invalid_messages += 1
            self.get_logger().warning(
                f'invalid JointState ignored ({self.invalid_messages} so far): {err}',
                throttle_duration_sec=LOG_THROTTLE_S)

    def _on_description(self, msg: String) -> None:
        try:
            human = HumanModel.from_urdf_string(msg.data)
        except (ValueError, ImportError) as err:
            self.get_logger().error(f'robot_description not usable, keeping '
                                    f'{self._online.human.name}: {err}')
            return
        self._online.set_human(human)
        self.human_model_changes += 1
        self.get_logger().info(f'human model from robot_description: {human.name}')

    def _on_goal(self, msg: PointStamped) -> None:
        frame = msg.header.frame_id
        if frame and frame != self.fixed_frame:
            self._reject('goal', FrameMismatchError(frame, self.fixed_frame, 'goal'))
            return
        point = [msg.point.x, msg.point.y, msg.point.z]
        if not all(math.isfinite(v) for v in point):
            self._online.set_goal(None)
            self.get_logger().info('goal cleared (non-finite point)')
            return
        if max(abs(v) for v in point) > MAX_BASE_POSITION:
            self.invalid_messages += 1
            self.get_logger().warning(f'goal {point} ignored: beyond {MAX_BASE_POSITION:g} m',
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return
        self._online.set_goal(point)

    def _on_odom(self, msg: Odometry) -> None:
        if self._planner is None:
            return
        try:
            pose = odometry_to_pose(msg, self.fixed_frame)
            q = self._planner.configuration_from_pose(pose.position, pose.yaw)
            # Freshness is judged by when it arrived (the node's clock), so that
            # a robot and a tracker on different clocks still work.
            self._planner.set_state(self.get_clock().now().nanoseconds, q)
        except FrameMismatchError as err:
            self._reject('odom', err)
        except (ValueError, TypeError, AttributeError) as err:
            self.invalid_robot_messages += 1
            self.get_logger().warning(f'invalid Odometry ignored: {err}',
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _on_robot_joint_state(self, msg: JointState) -> None:
        try:
            check_frame(msg.header.frame_id, self.fixed_frame, 'robot JointState')
            _, q = joint_state_to_array(msg, self._planner.robot.joint_names)
            self._planner.set_state(self.get_clock().now().nanoseconds, q)
        except FrameMismatchError as err:
            self._reject('odom', err)
        except (ValueError, TypeError, AttributeError) as err:
            self.invalid_robot_messages += 1
            self.get_logger().warning(f'invalid robot JointState ignored: {err}',
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _on_robot_goal(self, msg: PoseStamped) -> None:
        if self._planner is None:
            return
        position = msg.pose.position
        if all(math.isnan(v) for v in (position.x, position.y, position.z)):
            # An all-NaN position clears the goal (as a NaN /human/goal does): no
            # more plans, and one stopping plan so a controller does not go on
            # following the last one.
            if self._planner.set_goal(None):
                self.robot_goal_clears += 1
                self.get_logger().info('robot goal cleared')
                self._publish_stop(self.get_clock().now().nanoseconds)
                self._plan_status = 'no robot goal (cleared)'
            return
        try:
            pose = pose_stamped_to_pose(msg, self.fixed_frame)
            if self._planner.set_goal(pose.position):
                self.robot_goals += 1
                self.get_logger().info(f'robot goal ({pose.position[0]:.2f}, '
                                       f'{pose.position[1]:.2f})')
        except FrameMismatchError as err:
            self._reject('robot_goal', err)
        except (ValueError, TypeError, AttributeError) as err:
            self.invalid_robot_messages += 1
            self.get_logger().warning(f'invalid robot goal ignored: {err}',
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        scene = self._scene.update(msg)
        self._online.set_scene(scene)
        self.scene_updates += 1
        if self._scene.skipped:
            self.get_logger().warning('obstacle markers skipped: ' + '; '.join(self._scene.skipped),
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _drain(self) -> None:
        """Take every skeleton, odometry and goal message waiting in the middleware.

        The executor hands over one message per wait; at 30 Hz input and
        tens of milliseconds per cycle its overhead builds a backlog of
        seconds (and a goal that lags the skeleton by as much). Draining here
        gives each cycle the newest data, loses nothing and leaves nothing
        queued."""
        for sub in self._drained:
            with sub.handle:
                for _ in range(DRAIN_MOST):
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is None:
                        break
                    sub.callback(taken[0])

    def _on_timer(self) -> None:
        self._use_threads()
        if not self.context.ok():
            return
        started = time.perf_counter()
        try:
            self._drain()
            now = self.get_clock().now().nanoseconds
            if self._planner is not None and now >= self._next_plan_ns:
                self._next_plan_ns = max(self._next_plan_ns + self._plan_period_ns, now)
                if self._plan_cycle(now, started):      # it answers the person too
                    self._next_predict_ns = max(self._next_predict_ns + self._predict_period_ns,
                                                now)
                    return
            if now + self._tick_slack_ns < self._next_predict_ns:
                return                                  # a tick for plans only
            self._next_predict_ns = max(self._next_predict_ns + self._predict_period_ns, now)
            self._predict_cycle(now)
            self._prepare_next(started)
        finally:
            self.cycles += 1
            self.last_cycle_s = time.perf_counter() - started
            if self.last_cycle_s > self._tick_period_s:
                self.cycle_overruns += 1

    def _prepare_next(self, started: float) -> None:
        """The solver's preparation phase, after the cycle's prediction is out and
        only if it fits the rest of the tick: fresh goal rows for the next cycle
        (:meth:`OnlinePredictor.prepare`), which then needs no backward pass."""
        online = self._online
        if not online.optimise or not online.preparation_due():
            return
        stepping = online.preparation_steps()
        if time.perf_counter() - started + self._preparation_s[stepping] > self._tick_period_s:
            self.preparations_skipped += 1
            return
        begin = time.perf_counter()
        try:
            prepared = online.prepare()
        except Exception as err:  # noqa: BLE001 - the next cycle linearises as it would anyway
            self.get_logger().warning(f'preparation failed: {err}',
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return
        if prepared:
            self.preparations += 1
            self._preparation_s[stepping] = time.perf_counter() - begin

    def _late_stamps(self) -> List[int]:
        """The frames of the prediction cycles missed since the last answer (at
        most one per 1 / rate_hz: a 30 Hz stream at rate_hz 10 owes no frame
        between two ticks); the newest frame gets the cycle's full step."""
        return self._online.late_stamps(self._last_predicted, self._predict_period_ns)

    def _publish_late(self, predictions: List[Prediction]) -> None:
        """Answers to frames of missed cycles, oldest first (trajectory and key points)."""
        for earlier in predictions:
            self.predictions += 1
            self._publish_prediction(earlier, full=False)

    def _answered(self, prediction: Prediction, now: int, message: Optional[str]) -> None:
        """Publish the cycle's prediction of the newest frame and, with a
        ``message``, its diagnostics."""
        self._last_predicted = prediction.last_stamp_ns
        self.last_prediction = prediction
        self.predictions += 1
        self._publish_prediction(prediction)
        if message is not None:
            self._publish_diagnostics(now, prediction, message)

    def _predict_cycle(self, now: int) -> None:
        if not self._online.ready():
            self._publish_diagnostics(now, None, 'waiting for history')
            return
        if self.human_model_changes == 0 and not self._default_model_warned:
            # A stream without its URDF (e.g. `ros2 bag record /human/joint_states`)
            # is predicted with the default adult: say so once, it shifts key points.
            self._default_model_warned = True
            self.get_logger().warning(
                f'no {ROBOT_DESCRIPTION_TOPIC} received: using the default human model '
                f"'{self._online.human.name}' (the spec's adult); publish the subject's URDF "
                'there for its own segment lengths')
        newest = self._online.last_stamp()
        if newest == self._last_predicted:
            self._publish_diagnostics(now, None, 'no new state since the last prediction')
            return
        try:
            # The missed frames ride in the cycle's own network passes.
            prediction, late = self._online.step_with_late(now, self._late_stamps())
        except Exception as err:  # noqa: BLE001 - a cycle may fail, the node must not
            self.errors += 1
            self.get_logger().error(f'prediction failed ({self.errors} so far): {err}',
                                    throttle_duration_sec=LOG_THROTTLE_S)
            self._publish_diagnostics(now, None, f'prediction failed: {err}', error=True)
            return
        self._publish_late(late)
        self._answered(prediction, now, prediction.reason or 'optimised')

    def _publish_prediction(self, prediction: Prediction, full: bool = True) -> None:
        """The trajectory and its key points; with ``full`` also the path and, when
        optimised, the network's trajectory (frames answered late get the first two
        only, building messages in Python costs milliseconds; but one bent by a
        carried delta gets the network's too, so that a replay scores it as bent)."""
        self._trajectory_pub.publish(self.trajectory_message(prediction, self.fixed_frame))
        bent = prediction.delta_carried or (full and prediction.optimised)
        if bent and prediction.network_states_urdf is not None:
            self._network_pub.publish(arrays_to_joint_trajectory(
                JointTrajectory, prediction.last_stamp_ns, prediction.time_from_start_ns,
                prediction.network_states_urdf, STATE_NAMES, self.fixed_frame))
        self._markers_pub.publish(self.key_point_markers(prediction, self.fixed_frame))
        if not full:
            return
        states = prediction.states_urdf
        self._human_path_pub.publish(poses_to_path(
            PathMsg, prediction.stamps_ns, states[:, :3], states[:, 5], self.fixed_frame,
            prediction.last_stamp_ns))

    def _plan_budget(self, started: float) -> float:
        """Seconds left for the joint solve: the cycle's share less what this tick
        has already spent (draining the inputs). A loaded CPU stretches that
        work, and a fixed budget on top of it would push the tick past its period
        and every later frame's answer with it. Never below PLAN_MIN_SHARE of
        the share: the solve needs its first linearisation to plan at all."""
        share = PLAN_SHARE / self.plan_rate_hz
        return max(share - (time.perf_counter() - started), PLAN_MIN_SHARE * share)

    def _plan_cycle(self, now: int, started: float) -> bool:
        """One planning cycle; True when it took the tick (planned or failed)."""
        planner = self._planner
        ready, why = planner.ready(now)
        if not ready:
            self._plan_status = why
            return False
        answered = []

        def publish_person(human: Prediction, late: List[Prediction]) -> None:
            # The person's prediction goes out when it is final, which by default
            # (the robot yields) is before the robot's solve; the frames of missed
            # cycles (from the plan's own network pass) just before it.
            self._publish_late(late)
            if human.horizon > self._online.horizon:   # published like every prediction
                human = _first_frames(human, self._online.horizon)
            self._answered(human, now, None)
            answered.append(human)

        try:
            late = self._late_stamps()
            plan = planner.plan(now, self._plan_budget(started), on_human=publish_person,
                                late_stamps=late)
        except PlannerNotReady as err:
            self._plan_status = str(err)
            return False
        except Exception as err:  # noqa: BLE001 - a cycle may fail, the node must not
            self.plan_errors += 1
            self._plan_status = f'planning failed: {err}'
            self.get_logger().error(f'planning failed ({self.plan_errors} so far): {err}',
                                    throttle_duration_sec=LOG_THROTTLE_S)
            self._publish_stop(now)
            self._publish_diagnostics(now, None, self._plan_status, error=True)
            return True
        self.last_plan = plan
        self.plans += 1
        self._plan_status = ('stopping: ' + plan.reason) if plan.stopped else \
            ('planned' if plan.clear else 'planned, not clear of the safety distance')
        self.publish_plan(plan)
        self._publish_diagnostics(now, answered[-1] if answered else None, self._plan_status)
        return True

    def publish_plan(self, plan: RobotPlan) -> None:
        frame = self.fixed_frame
        self._plan_path_pub.publish(poses_to_path(PathMsg, plan.stamps_ns, plan.positions,
                                                  plan.yaws, frame, int(plan.stamps_ns[0])))
        self._plan_trajectory_pub.publish(arrays_to_joint_trajectory(
            JointTrajectory, int(plan.stamps_ns[0]), plan.stamps_ns - plan.stamps_ns[0], plan.q,
            self._planner.robot.joint_names, frame))
        self._plan_markers_pub.publish(footprint_markers(
            MarkerArray, int(plan.stamps_ns[0]), plan.positions, plan.yaws,
            max(self._planner.radius, 0.01), frame, stop=plan.stopped))

    def _publish_stop(self, now_ns: int) -> None:
        """A plan that holds the robot where it is (after a failed cycle)."""
        state = self._planner.state
        if state is None:
            return
        steps = self._planner.horizon + 1
        stamps = now_ns + np.round(np.arange(steps) * self._online.frame_ns).astype(np.int64)
        q = np.repeat(state.q[None], steps, axis=0)
        positions = self._planner.robot.positions(q)[:, self._planner.robot.frames.index(
            self._planner.frame)]
        yaws = q[:, 2] if self._planner.planar else np.zeros(steps)
        self._plan_path_pub.publish(poses_to_path(PathMsg, stamps, positions, yaws,
                                                  self.fixed_frame, now_ns))

    # ------------------------------------------------------------- messages
    @staticmethod
    def trajectory_message(prediction: Prediction, frame_id: str = FRAME_ID) -> JointTrajectory:
        msg = JointTrajectory()
        msg.header.stamp = _stamp(prediction.last_stamp_ns)
        msg.header.frame_id = frame_id
        msg.joint_names = list(STATE_NAMES)
        msg.points = [JointTrajectoryPoint(positions=row, time_from_start=_duration(dt))
                      for row, dt in zip(prediction.states_urdf, prediction.time_from_start_ns)]
        return msg

    @staticmethod
    def key_point_markers(prediction: Prediction, frame_id: str = FRAME_ID) -> MarkerArray:
        stamp = _stamp(prediction.last_stamp_ns)
        markers = []
        for i, name in enumerate(KEY_POINTS):
            marker = Marker()
            marker.header.stamp = stamp
            marker.header.frame_id = frame_id
            marker.ns = KEY_POINTS_NS
            marker.id = i
            marker.type = Marker.LINE_STRIP
            marker.action = Marker.ADD
            marker.pose.orientation.w = 1.0
            marker.scale.x = 0.02
            marker.color = _color(i)
            marker.lifetime = Duration(sec=1)
            marker.text = name
            marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                             for p in prediction.key_points[:, i]]
            markers.append(marker)
        return MarkerArray(markers=markers)

    def _publish_diagnostics(self, now_ns: int, prediction: Optional[Prediction], message: str,
                             error: bool = False) -> None:
        """Counters, and the timings of ``prediction`` (else the last one made)."""
        stats = self._online.stats()
        latest = prediction if prediction is not None else self.last_prediction
        status = DiagnosticStatus(name='hmp_predictor: prediction', hardware_id='hmp_predictor',
                                  message=message)
        if error:
            status.level = DiagnosticStatus.ERROR
        elif latest is not None and latest.fell_back:
            status.level = DiagnosticStatus.WARN
        else:
            status.level = DiagnosticStatus.OK
        values = {
            'ready': self._online.ready(),
            'predictions': self.predictions,
            'invalid_messages': self.invalid_messages,
            'dropped_duplicates': stats['duplicates'],
            'dropped_out_of_order': stats['out_of_order'],
            'dropped_too_fast': stats['too_fast'],
            'history_resets': stats['resets'],
            'history_resets_undone': stats['resets_undone'],
            'buffered_states': stats['buffered'],
            'errors': self.errors,
            'horizon': self._online.horizon,
            'optimise': self._online.optimise,
            'human_model': self._online.human.name,
            'human_model_default': self.human_model_changes == 0,
            'human_model_changes': self.human_model_changes,
            'obstacles': len(self._scene.scene),
            'scene_updates': self.scene_updates,
            'started_ns': self.started_ns,
            'uptime_s': f'{(now_ns - self.started_ns) / 1e9:.1f}',
            'cycles': self.cycles,
            'nice': current_nice(),
            'cycle_overruns': self.cycle_overruns,
            'solver_preparations': self.preparations,
            'solver_preparations_skipped': self.preparations_skipped,
            'last_cycle_time_ms': f'{self.last_cycle_s * 1e3:.1f}',
        }
        if latest is not None:
            values.update({
                'last_prediction_stamp_ns': latest.last_stamp_ns,
                'predict_time_ms': f'{latest.predict_time * 1e3:.3f}',
                'solve_time_ms': f'{latest.solve_time * 1e3:.3f}',
                'optimised': latest.optimised,
                'fell_back': latest.fell_back,
                'warm_started': latest.warm_started,
                'age_ms': f'{latest.age * 1e3:.1f}',
            })
            if latest.solver is not None:
                values['solver_status'] = latest.solver['status']
                values['solver_iterations'] = latest.solver['iterations']
                values['solver_linearisations'] = latest.solver.get('linearisations', 0)
            if latest.goal_error is not None:
                values['goal_error_m'] = f'{latest.goal_error:.4f}'
        values.update({f'rejected_{k}': v for k, v in self.rejected.items()})
        status.values = _key_values(values)
        statuses = [status]
        if self._planner is not None:
            statuses.append(self._plan_diagnostics())
        msg = DiagnosticArray(status=statuses)
        msg.header.stamp = _stamp(now_ns)
        self._diagnostics_pub.publish(msg)


    def _plan_diagnostics(self) -> DiagnosticStatus:
        plan = self.last_plan
        status = DiagnosticStatus(name='hmp_predictor: robot plan', hardware_id='hmp_predictor',
                                  message=self._plan_status)
        values = {'plans': self.plans, 'plan_errors': self.plan_errors,
                  'stops': self._planner.stops, 'invalid_robot_messages': self.invalid_robot_messages,
                  'rejected_odom': self.rejected['odom'],
                  'rejected_robot_goal': self.rejected['robot_goal'],
                  'robot_goals': self.robot_goals, 'robot_goal_clears': self.robot_goal_clears,
                  'has_goal': self._planner.goal is not None,
                  'has_state': self._planner.state is not None}
        level = DiagnosticStatus.OK
        if plan is not None:
            values.update({
                'plan_stamp_ns': int(plan.stamps_ns[0]),
                'min_distance_m': f'{plan.min_distance:.3f}',
                'clear': plan.clear,
                'stopped': plan.stopped,
                'robot_goal_error_m': f'{plan.goal_error:.3f}',
                'plan_solve_time_ms': f'{plan.solve_time * 1e3:.2f}',
                'plan_predict_time_ms': f'{plan.predict_time * 1e3:.2f}',
                'plan_iterations': plan.solver.get('iterations', 0),
                'plan_solver_status': plan.solver.get('status', ''),
                # 'time_budget' with this budget: the plan is the best found, not converged
                'plan_solve_budget_ms': '' if plan.solver.get('budget') is None
                else f"{plan.solver['budget'] * 1e3:.2f}",
                'plan_warm_started': plan.warm_started,
            })
            if plan.stopped or not plan.clear:
                level = DiagnosticStatus.WARN
        if self.plan_errors and self._plan_status.startswith('planning failed'):
            level = DiagnosticStatus.ERROR
        status.level = level
        status.values = _key_values(values)
        return status


def _first_frames(prediction: Prediction, frames: int) -> Prediction:
    network = prediction.network_states_urdf
    return dataclasses.replace(
        prediction, stamps_ns=prediction.stamps_ns[:frames],
        states_urdf=prediction.states_urdf[:frames], key_points=prediction.key_points[:frames],
        network_states_urdf=None if network is None else network[:frames])


def _key_values(values) -> List[KeyValue]:
    return [KeyValue(key=k, value=str(v).lower() if isinstance(v, bool) else str(v))
            for k, v in values.items()]


def spin(node: Node) -> None:
    """Spin on a single-threaded executor (measured: rclpy's multi-threaded one
    starves the inputs and halves the plan rate on two cores, its threads
    contending for the GIL with the compute cycles). Frames that arrive during
    a cycle wait in the subscription's queue, are buffered right after it, and
    the next cycle takes the newest and answers the rest in one batch."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin()
    except Exception:  # noqa: BLE001 - a cycle cut short by the shutdown (SIGTERM)
        if node.context.ok():
            raise
    finally:
        executor.shutdown()


def main(args: Optional[List[str]] = None) -> int:
    """Run the predictor until Ctrl-C; non-zero when it cannot start."""
    return run_node('hmp_predictor', PredictorNode, spin,
                    (PredictorNodeError, InvalidParameterValueException), args)


if __name__ == '__main__':
    sys.exit(main())
