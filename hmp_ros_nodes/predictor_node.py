"""``hmp_predictor``: online human motion prediction on ROS 2 topics.

    ros2 run hmp_ros predictor_node --ros-args -p horizon:=30 -p optimise:=true

Subscribes ``/human/joint_states`` (the observed 66-D state), the subject's
``/human/robot_description`` (transient local; rebuilds the kinematics),
``/human/goal`` and ``/scene/obstacles`` (both optional, for the delta
optimisation). At ``rate_hz`` it publishes the predicted future on
``/human/predicted_trajectory`` (JointTrajectory), its key points on
``/human/predicted_key_points`` (one LINE_STRIP per key point) and timings and
counters on ``/diagnostics``. The logic is :class:`hmp_ros.online.OnlinePredictor`;
this node converts messages and never dies of a bad input message.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import List, Optional

import rclpy
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from hmp_ros.bag_io import FRAME_ID, JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC
from hmp_ros.kinematics import HumanModel
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.online import DEFAULT_HORIZON, MAX_HORIZON, OnlinePredictor, Prediction
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.skeleton import KEY_POINTS, STATE_NAMES
from msg_adapters.joint_state import joint_state_to_array
from msg_adapters.markers import MarkerScene
from msg_adapters.time import ns_to_stamp_fields

from .entry import run_node

GOAL_TOPIC = '/human/goal'
OBSTACLES_TOPIC = '/scene/obstacles'
TRAJECTORY_TOPIC = '/human/predicted_trajectory'
KEY_POINTS_TOPIC = '/human/predicted_key_points'
DIAGNOSTICS_TOPIC = '/diagnostics'
KEY_POINTS_NS = 'hmp_predicted_key_points'
LOG_THROTTLE_S = 5.0
# Share of a prediction cycle the solver may use when the config sets no wall time.
SOLVE_SHARE = 0.5


class PredictorNodeError(RuntimeError):
    """The node cannot start (bad parameters, model or config)."""


def _default_model() -> str:
    from hmp_ros.evaluation.methods import default_model_path

    path = default_model_path()
    return '' if path is None else str(path)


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
        self.declare_parameter('model_path', _default_model(), ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Motion network checkpoint (.safetensors); default: the shipped model.',
            read_only=True))
        self.declare_parameter('horizon', DEFAULT_HORIZON, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description='Predicted frames at the model rate (30 = 1 s at 30 Hz).',
            integer_range=[IntegerRange(from_value=1, to_value=MAX_HORIZON, step=1)],
            read_only=True))
        self.declare_parameter('rate_hz', 10.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Predictions per second (a cycle is skipped when no new state came).',
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=200.0, step=0.0)],
            read_only=True))
        self.declare_parameter('optimise', False, ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL,
            description='Bend predictions toward /human/goal and away from /scene/obstacles.',
            read_only=True))
        self.declare_parameter('goal_key_point', 'rWrist', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description=f'Key point that /human/goal is for: one of {", ".join(KEY_POINTS)}.',
            read_only=True))
        self.declare_parameter('config', _default_config(), ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Optimisation settings (YAML); empty: built-in defaults.',
            read_only=True))
        self.declare_parameter('solve_time_budget', 0.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Seconds per solve; 0: the config\'s solver.wall_time, or half a '
                        'cycle if that is null.',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0, step=0.0)],
            read_only=True))
        self.declare_parameter('device', 'cpu', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description="Torch device of the network ('cpu', 'cuda', 'cuda:1', ...).",
            read_only=True))

        param = lambda name: self.get_parameter(name).value  # noqa: E731
        model_path = param('model_path')
        if not model_path:
            raise PredictorNodeError('no model: no checkpoint is shipped yet; set '
                                     "'model_path' (--ros-args -p model_path:=PATH)")
        if not Path(model_path).is_file():
            raise PredictorNodeError(f'model_path {model_path}: not found')
        try:
            predictor = MotionPredictor.from_checkpoint(model_path, device=param('device'))
        except (ValueError, RuntimeError, OSError) as err:
            raise PredictorNodeError(f'cannot load model {model_path}: {err}') from err
        rate_hz = float(param('rate_hz'))
        config = self._load_config(param('config'))
        budget = float(param('solve_time_budget'))
        if budget > 0:
            config = config.with_solver(wall_time=budget)
        elif config.solver.wall_time is None:
            config = config.with_solver(wall_time=SOLVE_SHARE / rate_hz)
        try:
            self._online = OnlinePredictor(predictor, HumanModel.default(), int(param('horizon')),
                                           config, bool(param('optimise')),
                                           str(param('goal_key_point')))
        except ValueError as err:
            raise PredictorNodeError(str(err)) from err
        if self._online.optimise:
            self._online.warm_up()

        self.model_path = model_path
        self.invalid_messages = 0
        self.errors = 0
        self.predictions = 0
        self._last_predicted: Optional[int] = None
        self.last_prediction: Optional[Prediction] = None
        self._scene = MarkerScene(frame_id=FRAME_ID)

        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joint_state, reliable)
        self.create_subscription(
            String, ROBOT_DESCRIPTION_TOPIC, self._on_description,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_subscription(PointStamped, GOAL_TOPIC, self._on_goal, 10)
        self.create_subscription(MarkerArray, OBSTACLES_TOPIC, self._on_obstacles, 10)
        self._trajectory_pub = self.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, 10)
        self._markers_pub = self.create_publisher(MarkerArray, KEY_POINTS_TOPIC, 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = self.create_timer(1.0 / rate_hz, self._on_timer)
        self.get_logger().info(
            f'predicting {self._online.horizon} frames at {predictor.rate:g} Hz every '
            f'{1 / rate_hz:.3g} s with {model_path}'
            + (f' (optimising, {config.solver.wall_time:.3g} s per solve)'
               if self._online.optimise else ''))

    @property
    def online(self) -> OnlinePredictor:
        return self._online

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
            stamp_ns, positions = joint_state_to_array(msg)
            if stamp_ns == 0:
                raise ValueError('header.stamp is zero (unstamped state)')
            before = self._online.stats()
            if not self._online.add(stamp_ns, positions):
                after = self._online.stats()
                self.get_logger().warning(
                    f'dropped a JointState stamped {stamp_ns} ns: '
                    + ('duplicate stamp' if after['duplicates'] > before['duplicates']
                       else 'older than the newest state')
                    + f" ({after['duplicates']} duplicates, {after['out_of_order']} out of "
                    'order so far)', throttle_duration_sec=LOG_THROTTLE_S)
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
        self.get_logger().info(f'human model from robot_description: {human.name}')

    def _on_goal(self, msg: PointStamped) -> None:
        frame = msg.header.frame_id
        if frame and frame != FRAME_ID:
            self.get_logger().warning(f'goal in frame {frame!r} ignored: goals must be in '
                                      f'{FRAME_ID!r}', throttle_duration_sec=LOG_THROTTLE_S)
            return
        point = [msg.point.x, msg.point.y, msg.point.z]
        if not all(math.isfinite(v) for v in point):
            self._online.set_goal(None)
            self.get_logger().info('goal cleared (non-finite point)')
            return
        self._online.set_goal(point)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        scene = self._scene.update(msg)
        self._online.set_scene(scene)
        if self._scene.skipped:
            self.get_logger().warning('obstacle markers skipped: ' + '; '.join(self._scene.skipped),
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _on_timer(self) -> None:
        now = self.get_clock().now().nanoseconds
        if not self._online.ready():
            self._publish_diagnostics(now, None, 'waiting for history')
            return
        if self._online.last_stamp() == self._last_predicted:
            self._publish_diagnostics(now, None, 'no new state since the last prediction')
            return
        try:
            prediction = self._online.step(now)
        except Exception as err:  # noqa: BLE001 - a cycle may fail, the node must not
            self.errors += 1
            self.get_logger().error(f'prediction failed ({self.errors} so far): {err}',
                                    throttle_duration_sec=LOG_THROTTLE_S)
            self._publish_diagnostics(now, None, f'prediction failed: {err}', error=True)
            return
        self._last_predicted = prediction.last_stamp_ns
        self.last_prediction = prediction
        self.predictions += 1
        self._trajectory_pub.publish(self.trajectory_message(prediction))
        self._markers_pub.publish(self.key_point_markers(prediction))
        self._publish_diagnostics(now, prediction, prediction.reason or 'optimised')

    # ------------------------------------------------------------- messages
    @staticmethod
    def trajectory_message(prediction: Prediction) -> JointTrajectory:
        msg = JointTrajectory()
        msg.header.stamp = _stamp(prediction.last_stamp_ns)
        msg.header.frame_id = FRAME_ID
        msg.joint_names = list(STATE_NAMES)
        msg.points = [JointTrajectoryPoint(positions=row, time_from_start=_duration(dt))
                      for row, dt in zip(prediction.states_urdf, prediction.time_from_start_ns)]
        return msg

    @staticmethod
    def key_point_markers(prediction: Prediction) -> MarkerArray:
        stamp = _stamp(prediction.last_stamp_ns)
        markers = []
        for i, name in enumerate(KEY_POINTS):
            marker = Marker()
            marker.header.stamp = stamp
            marker.header.frame_id = FRAME_ID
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
            'history_resets': stats['resets'],
            'buffered_states': stats['buffered'],
            'errors': self.errors,
            'horizon': self._online.horizon,
            'optimise': self._online.optimise,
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
        status.values = [KeyValue(key=k, value=str(v).lower() if isinstance(v, bool) else str(v))
                         for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = _stamp(now_ns)
        self._diagnostics_pub.publish(msg)


def main(args: Optional[List[str]] = None) -> int:
    """Run the predictor until Ctrl-C; non-zero when it cannot start."""
    return run_node('hmp_predictor', PredictorNode, rclpy.spin,
                    (PredictorNodeError, InvalidParameterValueException), args)


if __name__ == '__main__':
    sys.exit(main())
