"""Drive a live ``predictor_node`` from outside, as a robot's perception stack would.

Used by the live-fault tests and the soak and load benchmarks: the node runs in
a process of its own (:class:`NodeProcess`), a :class:`Probe` node in the
caller's process publishes the person (and robot inputs) and records what
comes back. Received messages are kept serialised with their arrival time and
decoded after the run: decoding every trajectory in Python while publishing
would load the probe's process enough to slow the node under test on two cores.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from hmp_ros.skeleton import STATE_NAMES
from msg_adapters.joint_state import array_to_joint_state


class NodeProcess:
    """A ROS node (``python -m module --ros-args ...``) in a process of its own."""

    def __init__(self, module: str, params: Optional[Dict[str, object]] = None,
                 env: Optional[Dict[str, str]] = None):
        self.module, self.params = module, dict(params or {})
        self.env = dict(os.environ, **(env or {}))
        self.process: Optional[subprocess.Popen] = None
        self.output = ''

    def start(self) -> 'NodeProcess':
        args = [sys.executable, '-m', self.module, '--ros-args']
        for key, value in self.params.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            args += ['-p', f'{key}:={text}']
        self.process = subprocess.Popen(args, env=self.env, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True)
        return self

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> Optional[int]:
        """Send ``sig`` (SIGKILL: killed), wait, keep its output; the exit code."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            out, _ = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, _ = self.process.communicate()
        self.output += out or ''
        return self.process.returncode


@dataclass
class Received:
    """One message as it arrived: monotonic and wall-clock receive times (ns)."""
    monotonic_ns: int
    wall_ns: int
    msg: object


class Probe(Node):
    """Publishes the person and the robot's inputs; records every output of the predictor."""

    OUTPUTS = {
        'trajectory': ('/human/predicted_trajectory', JointTrajectory),
        'diagnostics': ('/diagnostics', DiagnosticArray),
        'plan': ('/robot/planned_path', Path),
    }

    def __init__(self, context, name: str = 'hmp_probe', reliable_states: bool = False):
        super().__init__(name, context=context)
        states_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE if reliable_states
                                else ReliabilityPolicy.BEST_EFFORT)
        self.states_pub = self.create_publisher(JointState, '/human/joint_states', states_qos)
        self.description_pub = self.create_publisher(
            String, '/human/robot_description',
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.odom_pub = self.create_publisher(Odometry, '/odom', 10)
        self.robot_goal_pub = self.create_publisher(PoseStamped, '/robot/goal', 10)
        self.goal_pub = self.create_publisher(PointStamped, '/human/goal', 10)
        self.obstacles_pub = self.create_publisher(MarkerArray, '/scene/obstacles', 10)
        self._lock = threading.Lock()
        self._raw: Dict[str, List[Tuple[int, int, bytes]]] = {k: [] for k in self.OUTPUTS}
        for key, (topic, msg_type) in self.OUTPUTS.items():
            self.create_subscription(msg_type, topic, self._keeper(key), 200, raw=True)
        self._executor: Optional[SingleThreadedExecutor] = None
        self._thread: Optional[threading.Thread] = None

    def _keeper(self, key: str):
        def keep(data: bytes) -> None:
            with self._lock:
                self._raw[key].append((time.monotonic_ns(), time.time_ns(), data))
        return keep

    # ---------------------------------------------------------------- running
    def spin_in_background(self) -> 'Probe':
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()
        return self

    def shutdown(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
        self.destroy_node()

    def wait_for_predictor(self, node: Optional[NodeProcess] = None, timeout: float = 60.0) -> None:
        """Until the predictor subscribes to the skeleton (and has started its outputs)."""
        deadline = time.monotonic() + timeout
        while self.states_pub.get_subscription_count() < 1:
            if node is not None and not node.alive():
                node.stop()
                raise RuntimeError(f'the predictor exited: {node.output[-2000:]}')
            if time.monotonic() > deadline:
                raise TimeoutError('the predictor never subscribed to /human/joint_states')
            time.sleep(0.05)
        time.sleep(0.5)      # its publishers are matched by the probe's subscriptions too

    # ---------------------------------------------------------------- inputs
    def publish_state(self, stamp_ns: int, state: np.ndarray, frame_id: str = 'world') -> None:
        self.states_pub.publish(array_to_joint_state(JointState, stamp_ns, state, STATE_NAMES,
                                                     frame_id))

    def play(self, states: np.ndarray, rate_hz: float = 30.0, start_ns: Optional[int] = None,
             until: Optional[float] = None) -> List[Tuple[int, int]]:
        """Publish ``states`` at ``rate_hz``, stamped with the wall clock (or from
        ``start_ns``); returns (stamp_ns, monotonic publish time ns) per frame."""
        sent = []
        t0 = time.monotonic()
        period = 1.0 / rate_hz
        for i, state in enumerate(states):
            if until is not None and time.monotonic() - t0 > until:
                break
            stamp = time.time_ns() if start_ns is None else start_ns + int(round(i * 1e9 / rate_hz))
            self.publish_state(stamp, state)
            sent.append((stamp, time.monotonic_ns()))
            time.sleep(max(0.0, t0 + (i + 1) * period - time.monotonic()))
        return sent

    # ---------------------------------------------------------------- outputs
    def received(self, key: str, since_ns: int = 0) -> List[Received]:
        """Decoded messages of output ``key`` that arrived after monotonic ``since_ns``."""
        msg_type = self.OUTPUTS[key][1]
        with self._lock:
            raw = [r for r in self._raw[key] if r[0] >= since_ns]
        return [Received(m, w, deserialize_message(data, msg_type)) for m, w, data in raw]

    def latest(self, key: str, since_ns: int = 0) -> Optional[Received]:
        """The newest message of output ``key`` (arrived after ``since_ns``), decoded."""
        with self._lock:
            raw = self._raw[key][-1] if self._raw[key] else None
        if raw is None or raw[0] < since_ns:
            return None
        return Received(raw[0], raw[1], deserialize_message(raw[2], self.OUTPUTS[key][1]))

    def count(self, key: str) -> int:
        with self._lock:
            return len(self._raw[key])

    def clear(self) -> None:
        with self._lock:
            for value in self._raw.values():
                value.clear()


def trajectory_stamp_ns(msg: JointTrajectory) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def trajectory_positions(msg: JointTrajectory) -> np.ndarray:
    """(T, 66) positions of a predicted trajectory, in STATE_NAMES order."""
    index = [list(msg.joint_names).index(n) for n in STATE_NAMES]
    return np.array([np.asarray(p.positions)[index] for p in msg.points])


def diagnostic_values(msg: DiagnosticArray, name: str = 'hmp_predictor: prediction'
                      ) -> Optional[Dict[str, str]]:
    """The key-values of one status of a diagnostics message, or None."""
    for status in msg.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return None


def latest_diagnostics(probe: Probe, name: str = 'hmp_predictor: prediction'
                       ) -> Optional[Dict[str, str]]:
    for received in reversed(probe.received('diagnostics')):
        values = diagnostic_values(received.msg, name)
        if values is not None:
            return values
    return None


def malformed_joint_states(count: int, valid: np.ndarray, rng: np.random.Generator,
                           now_ns: int) -> List[JointState]:
    """``count`` JointStates a tracker in trouble sends: wrong lengths, NaN, Inf,
    absurd values, empty, unknown or duplicate names, stamps far back, zero
    or far ahead, another frame. (None of them is a valid state.)"""
    names = list(STATE_NAMES)
    out = []
    for i in range(count):
        kind = i % 10
        state = np.array(valid[i % len(valid)], dtype=np.float64)
        stamp = now_ns + i * 1_000_000
        msg_names = list(names)
        frame = 'world'
        if kind == 0:
            state = state[:int(rng.integers(0, 65))]
        elif kind == 1:
            state[int(rng.integers(0, 66))] = np.nan
        elif kind == 2:
            state[int(rng.integers(0, 66))] = np.inf * rng.choice([-1, 1])
        elif kind == 3:
            state[int(rng.integers(0, 66))] = 1e30
        elif kind == 4:
            state, msg_names = np.zeros(0), []
        elif kind == 5:
            msg_names[int(rng.integers(0, 66))] = 'tailRotX'
        elif kind == 6:
            msg_names[1] = msg_names[0]
        elif kind == 7:
            stamp = 0
        elif kind == 8:
            frame = 'camera_link'
        else:
            state = state + np.concatenate(([1e3], np.zeros(65)))  # 1 km away, 1 ms later
        msg = JointState()
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
        msg.name = msg_names
        msg.position = [float(v) for v in state]
        out.append(msg)
    return out


def run_probe_context():
    """A private rclpy context (so probe and test nodes never see other tests' nodes)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    return context


def percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if len(values) else float('nan')
