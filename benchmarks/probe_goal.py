"""Issue 8's goal probe: held-out clips at 30 Hz into predictor_node with
optimise:=true and rate_hz:=30, the true wrist position one second ahead sent as
/human/goal every frame; measures the answered fraction and the distance between
the published end-of-horizon wrist (/human/predicted_key_points) and the goal.

    make venv && .venv/bin/python benchmarks/probe_goal.py [--clips 3] [--content walk]

``--content walk`` (default) plays the shipped test-split walks of bags/;
``raise-up-right-hand`` extracts test-split raises from ../shared. Each clip
starts with 1.5 s of its first frame (the person standing), so that the
predictor has its history before the motion, and with the subject's URDF on
/human/robot_description (transient local), as a recording carries it.

The node runs in its own process; this process plays the clip. ROS traffic
stays on this machine (set ROS_DOMAIN_ID to keep it apart from other graphs).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from hmp_ros.late_answers import LATE_ANSWER_MODES  # noqa: E402
from hmp_ros.online import DEFAULT_HORIZON  # noqa: E402  (the node's horizon, not set here)

SHARED = ROOT.parent / 'shared' / 'data' / 'bandai-namco-2'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--clips', type=int, default=3)
    parser.add_argument('--content', default='walk')
    parser.add_argument('--config', type=Path, default=None,
                        help='optimisation YAML for the node (default: its own default)')
    parser.add_argument('--late-answers', default=None, choices=LATE_ANSWER_MODES,
                        help="the node's late_answers (default: its own default)")
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))

    import rclpy
    from geometry_msgs.msg import PointStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory
    from visualization_msgs.msg import MarkerArray

    from hmp_ros import dataset
    from hmp_ros.skeleton import KEY_POINT_INDEX
    from msg_adapters.joint_state import array_to_joint_state

    if args.content == 'walk':
        from hmp_ros.sample_bags import shipped_walking_bags
        motions = dataset.load_motions(shipped_walking_bags()[:args.clips], split='all',
                                       progress=False)
    else:
        archive = SHARED / f'{args.content}.tar.xz'
        with tarfile.open(archive) as tar, tempfile.TemporaryDirectory() as tmp:
            names = sorted(n for n in tar.getnames() if n.endswith('.bvh')
                           and dataset.is_test_file(Path(n).stem))[:args.clips]
            tar.extractall(tmp, members=[tar.getmember(n) for n in names], filter='data')
            motions = dataset.load_motions([Path(tmp) / n for n in names], progress=False)
    extra = [] if args.config is None else ['-p', f'config:={args.config.resolve()}']
    if args.late_answers is not None:
        extra += ['-p', f'late_answers:={args.late_answers}']
    node = subprocess.Popen([sys.executable, '-m', 'hmp_ros_nodes.predictor_node', '--ros-args',
                             '-p', 'optimise:=true', '-p', 'rate_hz:=30.0', '-p', 'plan:=false']
                            + extra)
    rclpy.init()
    probe = Node('hmp_goal_probe')
    states_pub = probe.create_publisher(JointState, '/human/joint_states', 50)
    goal_pub = probe.create_publisher(PointStamped, '/human/goal', 50)
    # The subject's own URDF, as a recording carries it: the goal is that subject's
    # wrist, and the default adult's segment lengths would shift it by centimetres.
    description_pub = probe.create_publisher(
        String, '/human/robot_description',
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    raw = []
    probe.create_subscription(MarkerArray, '/human/predicted_key_points', raw.append, 100,
                              raw=True)
    # The node publishes the network's own trajectory with a cycle's own (solved)
    # answer only, not with the frames it answers late: it tells the two apart.
    solved_stamps = set()
    probe.create_subscription(
        JointTrajectory, '/human/network_trajectory',
        lambda m: solved_stamps.add(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), 100)
    executor = SingleThreadedExecutor()
    executor.add_node(probe)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    wrist = KEY_POINT_INDEX['rWrist']
    goals, sent = {}, []
    try:
        deadline = time.monotonic() + 60
        while states_pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise SystemExit('probe: the predictor never subscribed')
            time.sleep(0.1)
        time.sleep(2.0)
        offset = 10**12
        lead = 45   # 1.5 s standing still before the clip
        for motion in motions:
            description_pub.publish(String(data=motion.model.to_urdf()))
            time.sleep(0.5)
            states = np.concatenate((np.repeat(motion.states[:1], lead, 0), motion.states))
            truth = motion.model.key_points(states)[:, wrist]
            for i in range(len(states) - 30):
                stamp = offset + int(round(i * 1e9 / motion.rate))
                goal = PointStamped()
                goal.header.frame_id = 'world'
                goal.point.x, goal.point.y, goal.point.z = (float(v) for v in truth[i + 30])
                goal_pub.publish(goal)
                states_pub.publish(array_to_joint_state(JointState, stamp, states[i]))
                goals[stamp] = truth[i + 30]
                if i >= lead:
                    sent.append(stamp)
                time.sleep(1 / 30)
            offset += 10**11   # the next clip starts a fresh history (a jump in time)
            time.sleep(1.0)
        time.sleep(2.0)
    finally:
        executor.shutdown()
        node.terminate()
        node.wait(timeout=10)
    errors, answered, solved = [], set(), []
    continued = 0
    for blob in raw:
        msg = deserialize_message(blob, MarkerArray)
        marker = next(m for m in msg.markers if m.id == wrist)
        continued += int(len(marker.points) < DEFAULT_HORIZON)
        stamp = marker.header.stamp.sec * 10**9 + marker.header.stamp.nanosec
        if stamp in goals and marker.points:
            p = marker.points[-1]
            answered.add(stamp)
            errors.append(float(np.linalg.norm(np.array([p.x, p.y, p.z]) - goals[stamp])))
            solved.append(stamp in solved_stamps)
    fraction = len(answered & set(sent)) / max(1, len(sent))
    errors, solved = np.asarray(errors), np.asarray(solved, dtype=bool)

    def median_cm(values) -> str:
        return f'{np.median(values) * 100:.1f} cm' if len(values) else '-'

    print(f'probe: {len(motions)} held-out {args.content} clips, {len(sent)} frames; answered '
          f'{fraction:.1%}; end-of-horizon wrist to goal: median {median_cm(errors)}, p95 '
          f'{np.percentile(errors, 95) * 100:.1f} cm ({len(errors)} predictions: '
          f'{int(solved.sum())} solved in their own cycle, median {median_cm(errors[solved])}; '
          f'{int((~solved).sum())} answered late, median '
          f'{median_cm(errors[~solved])})')
    # Late answers continued from a newer cycle start after the frames observed meanwhile.
    print(f'probe: late answers continued from a newer cycle: {continued} of {len(raw)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
