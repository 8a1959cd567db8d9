"""``hmp_bag_player``: replays a human bag on ``/human/joint_states``.

    ros2 run hmp_ros bag_player --ros-args -p bag:=recording.mcap -p rate_scale:=2.0
    ros2 run hmp_ros bag_player --ros-args -p bag:=recording.mcap -p evaluate:=true -p report:=out/replay

The timing logic is :class:`hmp_ros.replay.ReplaySchedule`; this node only
reads the bag, publishes and exits when playback ends (unless looping).

With ``evaluate:=true`` it also listens to the predictor
(``/human/predicted_trajectory``, ``/human/network_trajectory``,
``/robot/planned_path``), waits ``evaluate_grace_s`` after the last frame,
then writes ``report.json`` and error plots into ``report`` and prints the
table. The scoring is :class:`hmp_ros.live_evaluation.LiveEvaluation`.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import (
    InvalidParameterTypeException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from hmp_ros.bag_io import (
    FRAME_ID,
    JOINT_STATES_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    HumanBagError,
    default_model_warning,
    read_human_bag,
)
from hmp_ros.replay import ReplaySchedule
from hmp_ros.safe_io import one_line, staged_directory
from hmp_ros.skeleton import STATE_NAMES
from msg_adapters.joint_state import array_to_joint_state
from msg_adapters.path import path_to_arrays
from msg_adapters.time import stamp_to_ns
from msg_adapters.trajectory import joint_trajectory_to_arrays

from .entry import run_node

# Frames published per timer tick at most, so a stalled process catches up
# over several ticks instead of flooding the depth-10 queue at once.
MAX_FRAMES_PER_TICK = 50
TRAJECTORY_TOPIC = '/human/predicted_trajectory'
NETWORK_TRAJECTORY_TOPIC = '/human/network_trajectory'
PLANNED_PATH_TOPIC = '/robot/planned_path'
DEFAULT_REPORT_DIR = Path('out') / 'replay'
# The defaults of hmp_ros.live_evaluation (the forecast experiment's horizons),
# spelled out so that a player that does not evaluate never imports torch (seconds).
# test_bag_player checks they agree.
DEFAULT_HORIZONS_MS = (125.0, 250.0, 375.0, 500.0, 625.0, 750.0, 875.0, 1000.0)
DEFAULT_ROBOT_RADIUS = 0.3
DEFAULT_SAFETY_DISTANCE = 0.2
LOG_THROTTLE_S = 5.0


class BagPlayerError(RuntimeError):
    """The node cannot start (bad parameters or bag)."""


_TYPE_NAMES = {ParameterType.PARAMETER_STRING: 'a string',
               ParameterType.PARAMETER_DOUBLE: 'a double',
               ParameterType.PARAMETER_BOOL: 'true or false',
               ParameterType.PARAMETER_INTEGER: 'an integer',
               ParameterType.PARAMETER_DOUBLE_ARRAY: 'a list of doubles'}

# (name, default, type, description); all read-only, checked by _check_parameters.
_PARAMETERS = (
    ('bag', '', ParameterType.PARAMETER_STRING,
     'Human bag to replay (rosbag2 directory, .mcap or .db3 file). Required.'),
    ('rate_scale', 1.0, ParameterType.PARAMETER_DOUBLE,
     'Playback speed relative to the recording (2.0 = twice as fast); > 0.'),
    ('loop', False, ParameterType.PARAMETER_BOOL,
     'Restart at the end; stamps keep increasing across loops.'),
    ('wait_for_subscribers', 0, ParameterType.PARAMETER_INTEGER,
     'Hold playback until this many joint state subscribers are matched; >= 0.'),
    ('evaluate', False, ParameterType.PARAMETER_BOOL,
     'Score the predictor\'s trajectories and robot plans against the bag '
     'and write a report at the end (needs loop:=false).'),
    ('report', '', ParameterType.PARAMETER_STRING,
     'Directory for report.json and plots (evaluate:=true); '
     f'empty: ./{DEFAULT_REPORT_DIR}.'),
    ('horizons_ms', list(DEFAULT_HORIZONS_MS), ParameterType.PARAMETER_DOUBLE_ARRAY,
     'Scored prediction horizons in milliseconds (as hmp evaluate); each > 0.'),
    ('robot_radius', DEFAULT_ROBOT_RADIUS, ParameterType.PARAMETER_DOUBLE,
     'Robot body radius (m) subtracted from its plan\'s distance to the person; >= 0.'),
    ('safety_distance', DEFAULT_SAFETY_DISTANCE, ParameterType.PARAMETER_DOUBLE,
     'A plan that comes closer than this (m, robot surface to the '
     'person\'s true key points) counts as a collision; >= 0.'),
    ('evaluate_grace_s', 2.0, ParameterType.PARAMETER_DOUBLE,
     'Seconds to wait after the last frame for the last predictions; >= 0.'),
)


def _check_parameters(param) -> None:
    """Refuse out-of-range values at start-up, naming the parameter. The
    parameters are read-only, so descriptor ranges (checked by rclpy only when
    a value is set) would add nothing to this."""
    if not param('bag'):
        raise BagPlayerError("parameter 'bag' is required (--ros-args -p bag:=PATH)")
    rate = param('rate_scale')
    if not (math.isfinite(rate) and rate > 0):
        raise BagPlayerError(f"parameter 'rate_scale' must be a positive number, got {rate!r}")
    if param('wait_for_subscribers') < 0:
        raise BagPlayerError(f"parameter 'wait_for_subscribers' must be >= 0, got "
                             f"{param('wait_for_subscribers')}")
    for name in ('robot_radius', 'safety_distance', 'evaluate_grace_s'):
        value = param(name)
        if not (math.isfinite(value) and value >= 0):
            raise BagPlayerError(f'parameter {name!r} must be a number >= 0, got {value!r}')
    horizons = list(param('horizons_ms'))
    if not horizons or not all(math.isfinite(h) and h > 0 for h in horizons):
        raise BagPlayerError(f"parameter 'horizons_ms' must be a non-empty list of positive "
                             f"milliseconds, got {horizons!r}")


def _check_writable_dir(path: Path) -> None:
    """``path`` is, or can be created as, a directory this process can write."""
    if path.exists() and not path.is_dir():
        raise BagPlayerError(f'report directory {path} exists and is not a directory')
    ancestor = path
    while not ancestor.exists():
        ancestor = ancestor.parent
    try:
        # A real write where the staged report will be made (os.access says
        # yes to root and knows nothing of read-only or virtual file systems).
        os.rmdir(tempfile.mkdtemp(prefix='.hmp_probe.', dir=ancestor))
    except OSError as err:
        raise BagPlayerError(f'report directory {path} cannot be written: '
                             f'{one_line(err)}') from None


class BagPlayer(Node):
    """Publishes a recorded human on ``/human/joint_states`` at its recorded timing."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('hmp_bag_player', **node_kwargs)
        for name, default, ptype, description in _PARAMETERS:
            try:
                self.declare_parameter(name, default, ParameterDescriptor(
                    type=ptype, description=description, read_only=True))
            except ParameterException as err:
                # rclpy's own message is a traceback away from the user: say
                # which parameter wants what, in one line.
                raise BagPlayerError(self._parameter_error(name, ptype, err)) from None

        def param(name: str):
            try:
                return self.get_parameter(name).value
            except ParameterUninitializedException:
                # `-p horizons_ms:=[]`: an empty list has no type in ROS.
                raise BagPlayerError(f'parameter {name!r} has no value (an empty list is '
                                     'untyped in ROS; give at least one element)') from None

        _check_parameters(param)
        bag = param('bag')
        try:
            # The default-model warning goes to this node's log instead (below).
            self._recording = read_human_bag(bag, warn=False)
            self._schedule = ReplaySchedule(
                self._recording.stamps_ns,
                rate_scale=param('rate_scale'),
                loop=param('loop'),
            )
        except (FileNotFoundError, HumanBagError, ValueError) as err:
            raise BagPlayerError(str(err)) from err
        self._wait_for = int(param('wait_for_subscribers'))
        self._bag = bag
        self._evaluation = None  # a hmp_ros.live_evaluation.LiveEvaluation when evaluating
        self.report: Optional[Dict[str, Any]] = None
        self.report_dir: Optional[Path] = None
        self.invalid_messages = 0
        self._finished_ns: Optional[int] = None
        if param('evaluate'):
            self._setup_evaluation(param)

        self._states_pub = self.create_publisher(
            JointState, JOINT_STATES_TOPIC,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # Transient-local: late joiners (robot_state_publisher, RViz) still get it.
        self._description_pub = self.create_publisher(
            String, ROBOT_DESCRIPTION_TOPIC,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        if self._recording.urdf is not None:
            self._description_pub.publish(String(data=self._recording.urdf))
        else:
            # Nothing is published for it: the bag has no description, and
            # subscribers fall back to their own default as the scoring does.
            self.get_logger().warning(default_model_warning(bag))

        # Steady clock: playback speed must not follow use_sim_time or wall jumps.
        self._clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(
            self._schedule.tick_ns / 1e9, self._on_tick, clock=self._clock)
        self.get_logger().info(
            f'replaying {len(self._recording)} states from {bag} '
            f'at x{self._schedule.rate_scale:g}{" (looping)" if self._schedule.loop else ""}')

    def _parameter_error(self, name: str, ptype: int, err: ParameterException) -> str:
        if isinstance(err, InvalidParameterTypeException):
            given = getattr(self, '_parameter_overrides', {}).get(name)  # rclpy's, private
            if given is None:
                return f'parameter {name!r} must be {_TYPE_NAMES[ptype]}: {one_line(err)}'
            value = given.value
            hint = (f' (write {float(value)!r})' if ptype == ParameterType.PARAMETER_DOUBLE
                    and isinstance(value, int) and not isinstance(value, bool) else '')
            return (f'parameter {name!r} must be {_TYPE_NAMES[ptype]}, got '
                    f'{type(value).__name__} {value!r}{hint}')
        return f'parameter {name!r}: {one_line(err)}'

    def _setup_evaluation(self, param) -> None:
        from hmp_ros.live_evaluation import LiveEvaluation

        if self._schedule.loop:
            raise BagPlayerError('evaluate:=true needs loop:=false (looped stamps are not in '
                                 'the bag)')
        grace = float(param('evaluate_grace_s'))
        self._grace_ns = int(round(grace * 1e9))
        try:
            self._evaluation = LiveEvaluation.from_recording(
                self._recording, horizons_ms=list(param('horizons_ms')),
                robot_radius=float(param('robot_radius')),
                safety_distance=float(param('safety_distance')), frame_id=FRAME_ID)
        except ValueError as err:
            raise BagPlayerError(f'{self._bag}: cannot evaluate: {one_line(err)}') from err
        self.report_dir = Path(param('report') or DEFAULT_REPORT_DIR).resolve()
        _check_writable_dir(self.report_dir)   # fail now, not after the whole replay
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointTrajectory, TRAJECTORY_TOPIC,
                                 lambda msg: self._on_trajectory(msg, False), qos)
        self.create_subscription(JointTrajectory, NETWORK_TRAJECTORY_TOPIC,
                                 lambda msg: self._on_trajectory(msg, True), qos)
        self.create_subscription(PathMsg, PLANNED_PATH_TOPIC, self._on_plan, qos)

    @property
    def evaluating(self) -> bool:
        return self._evaluation is not None

    @property
    def done(self) -> bool:
        """True when every frame has been published (never when looping) and, when
        evaluating, the report has been made."""
        return self._schedule.finished and (not self.evaluating or self.report is not None)

    def _invalid(self, what: str, err: Exception) -> None:
        self.invalid_messages += 1
        self.get_logger().warning(f'invalid {what} ignored ({self.invalid_messages} so far): '
                                  f'{err}', throttle_duration_sec=LOG_THROTTLE_S)

    def _on_trajectory(self, msg: JointTrajectory, network: bool) -> None:
        wall = time.monotonic_ns()
        try:
            stamp, times, states = joint_trajectory_to_arrays(msg)
            self._evaluation.trajectory_received(stamp, times, states, wall, network=network)
        except (ValueError, TypeError, AttributeError) as err:
            self._invalid(NETWORK_TRAJECTORY_TOPIC if network else TRAJECTORY_TOPIC, err)

    def _on_plan(self, msg: PathMsg) -> None:
        wall = time.monotonic_ns()
        try:
            frame_id, stamps, positions, _ = path_to_arrays(msg)
            if not self._evaluation.plan_received(frame_id, stamp_to_ns(msg.header.stamp),
                                                  stamps, positions, wall) \
                    and frame_id != FRAME_ID:
                self.get_logger().warning(
                    f'{PLANNED_PATH_TOPIC} in frame {frame_id!r} not scored: the bag is in '
                    f'{FRAME_ID!r}', throttle_duration_sec=LOG_THROTTLE_S)
        except (ValueError, TypeError, AttributeError) as err:
            self._invalid(PLANNED_PATH_TOPIC, err)

    @property
    def published(self) -> int:
        return self._schedule.emitted

    def _on_tick(self) -> None:
        now = self._clock.now().nanoseconds
        if not self._schedule.started:
            if self._states_pub.get_subscription_count() < self._wait_for:
                return
            self._schedule.start(now)
        if self._finished_ns is not None:
            # Evaluating: the last predictions may still be on their way.
            if now - self._finished_ns >= self._grace_ns:
                self._timer.cancel()
                self.finish_evaluation()
            return
        for frame in self._schedule.due(now, limit=MAX_FRAMES_PER_TICK):
            self._states_pub.publish(array_to_joint_state(
                JointState, frame.stamp_ns, self._recording.states[frame.index],
                STATE_NAMES, FRAME_ID))
            if self._evaluation is not None:
                self._evaluation.frame_published(frame.stamp_ns, time.monotonic_ns())
        if self._schedule.finished:
            self.get_logger().info(f'playback finished: {self._schedule.emitted} states')
            if self._evaluation is None:
                self._timer.cancel()
            else:
                self._finished_ns = now

    def finish_evaluation(self) -> Dict[str, Any]:
        """Score what arrived, write report.json and plots, print the table."""
        from hmp_ros.evaluation.report import format_table, write_report
        from hmp_ros.live_evaluation import format_live

        report = self._evaluation.report()
        report['live'].update({'bag': str(self._bag), 'rate_scale': self._schedule.rate_scale,
                               'grace_s': self._grace_ns / 1e9,
                               'invalid_messages': self.invalid_messages})
        # Which body the truth's key points come from (issue 9: a bag without
        # a description is scored with the default one, and its errors shift).
        report['human_model'] = {'model': self._recording.human_model,
                                 'default': self._recording.urdf is None}
        try:
            # Staged: a failure while writing leaves no partial report.
            with staged_directory(self.report_dir) as staging:
                staged = write_report(report, staging)
            written = [self.report_dir / p.relative_to(staging) for p in staged]
        except OSError as err:
            raise BagPlayerError(f'cannot write the report into {self.report_dir}: '
                                 f'{one_line(err)}') from err
        print(f'\nreplay of {self._bag}: error [m] by horizon, {report["n_windows"]} windows')
        print(format_table(report))
        print(format_live(report), flush=True)
        for path in written:
            self.get_logger().info(f'wrote {path}')
        self.report = report
        return report

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait until reliable subscribers acknowledged everything published."""
        return self._states_pub.wait_for_all_acked(Duration(seconds=timeout_s))


def _play(node: BagPlayer) -> None:
    while rclpy.ok() and not node.done:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.flush()


def main(args: Optional[List[str]] = None) -> int:
    """Run the player until playback ends (or Ctrl-C); non-zero on a bad bag."""
    return run_node('hmp_bag_player', BagPlayer, _play, (BagPlayerError,), args)


if __name__ == '__main__':
    sys.exit(main())
