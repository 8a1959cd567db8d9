"""``hmp_bag_player``: replays a human bag on ``/human/joint_states``.

    ros2 run hmp_ros bag_player --ros-args -p bag:=recording.mcap -p rate_scale:=2.0

The timing logic is :class:`hmp_ros.replay.ReplaySchedule`; this node only
reads the bag, publishes and exits when playback ends (unless looping).
"""

from __future__ import annotations

import sys
from typing import List, Optional

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hmp_ros.bag_io import (
    FRAME_ID,
    JOINT_STATES_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    HumanBagError,
    read_human_bag,
)
from hmp_ros.replay import ReplaySchedule
from hmp_ros.skeleton import STATE_NAMES
from msg_adapters.joint_state import array_to_joint_state

from .entry import run_node

# Frames published per timer tick at most, so a stalled process catches up
# over several ticks instead of flooding the depth-10 queue at once.
MAX_FRAMES_PER_TICK = 50


class BagPlayerError(RuntimeError):
    """The node cannot start (bad parameters or bag)."""


class BagPlayer(Node):
    """Publishes a recorded human on ``/human/joint_states`` at its recorded timing."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('hmp_bag_player', **node_kwargs)
        self.declare_parameter('bag', '', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='Human bag to replay (rosbag2 directory, .mcap or .db3 file). Required.',
            read_only=True,
        ))
        self.declare_parameter('rate_scale', 1.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='Playback speed relative to the recording (2.0 = twice as fast).',
            read_only=True,
        ))
        self.declare_parameter('loop', False, ParameterDescriptor(
            type=ParameterType.PARAMETER_BOOL,
            description='Restart at the end; stamps keep increasing across loops.',
            read_only=True,
        ))
        self.declare_parameter('wait_for_subscribers', 0, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER,
            description='Hold playback until this many joint state subscribers are matched.',
            read_only=True,
        ))

        bag = self.get_parameter('bag').value
        if not bag:
            raise BagPlayerError("parameter 'bag' is required (--ros-args -p bag:=PATH)")
        try:
            self._recording = read_human_bag(bag)
            self._schedule = ReplaySchedule(
                self._recording.stamps_ns,
                rate_scale=self.get_parameter('rate_scale').value,
                loop=self.get_parameter('loop').value,
            )
        except (FileNotFoundError, HumanBagError, ValueError) as err:
            raise BagPlayerError(str(err)) from err
        self._wait_for = max(0, int(self.get_parameter('wait_for_subscribers').value))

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

        # Steady clock: playback speed must not follow use_sim_time or wall jumps.
        self._clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(
            self._schedule.tick_ns / 1e9, self._on_tick, clock=self._clock)
        self.get_logger().info(
            f'replaying {len(self._recording)} states from {bag} '
            f'at x{self._schedule.rate_scale:g}{" (looping)" if self._schedule.loop else ""}')

    @property
    def done(self) -> bool:
        """True when every frame has been published (never when looping)."""
        return self._schedule.finished

    @property
    def published(self) -> int:
        return self._schedule.emitted

    def _on_tick(self) -> None:
        now = self._clock.now().nanoseconds
        if not self._schedule.started:
            if self._states_pub.get_subscription_count() < self._wait_for:
                return
            self._schedule.start(now)
        for frame in self._schedule.due(now, limit=MAX_FRAMES_PER_TICK):
            self._states_pub.publish(array_to_joint_state(
                JointState, frame.stamp_ns, self._recording.states[frame.index],
                STATE_NAMES, FRAME_ID))
        if self._schedule.finished:
            self._timer.cancel()
            self.get_logger().info(f'playback finished: {self._schedule.emitted} states')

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
