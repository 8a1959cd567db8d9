"""The main job end to end (``make demo``): a recorded person, both nodes, a robot in the loop.

1. ``predictor_node`` (shipped model, 30 Hz predictions, 10 Hz robot plans) and
   ``bag_player`` (a shipped test-split walk, ``evaluate:=true``) run as their
   own processes; this process simulates a mobile robot that follows
   ``/robot/planned_path`` (ideal tracking) and reports ``/odom``, with its
   goal across the person's path. The player scores every prediction against
   the bag's own future and the robot's plans against the person's true
   future, writes its report and exits.
2. The closed-loop crossing on every shipped walk (``hmp evaluate
   --experiment closed_loop``'s core), with a top-view picture.

Needs nothing outside the repository: the bags in ``bags/`` are converted
test-split clips (see ``bags/README.md``). Writes ``out/demo/report.json``
(``live``: the replay report, ``closed_loop``: the crossing report) and
``out/demo/closed_loop_top_view.png``; exits non-zero when a step fails.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ROS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}


def say(text: str) -> None:
    print(f'demo: {text}', file=sys.stderr, flush=True)


def simulated_robot(stop: threading.Event, start, goal, context):
    """A node following the latest plan; returns its executed positions."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from msg_adapters.path import path_to_arrays
    from msg_adapters.robot import StampedPose, pose_to_odometry, pose_to_pose_stamped

    node = Node('hmp_demo_robot', context=context)
    odom_pub = node.create_publisher(Odometry, '/odom', 10)
    goal_pub = node.create_publisher(PoseStamped, '/robot/goal', 10)
    latest = {}

    def on_plan(msg):
        latest['plan'] = (time.monotonic(), path_to_arrays(msg))

    node.create_subscription(PathMsg, '/robot/planned_path', on_plan, 10)
    heading = float(np.arctan2(*(goal - start)[::-1]))
    pose = np.array([start[0], start[1], heading])
    executed = []

    def tick():
        nonlocal pose
        if 'plan' in latest:
            received, (_, stamps, positions, yaws) = latest['plan']
            k = int(min(len(stamps) - 1, round((time.monotonic() - received) * 30)))
            pose = np.array([positions[k, 0], positions[k, 1], yaws[k]])
        now = node.get_clock().now().nanoseconds
        odom_pub.publish(pose_to_odometry(Odometry, StampedPose(
            now, 'world', np.array([pose[0], pose[1], 0.0]), pose[2])))
        goal_pub.publish(pose_to_pose_stamped(PoseStamped, StampedPose(
            now, 'world', np.array([goal[0], goal[1], 0.0]), heading)))
        executed.append(pose.copy())

    node.create_timer(1 / 30, tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    return executed


def live_replay(bag: Path, out: Path, timeout_s: float) -> dict:
    import rclpy

    from hmp_ros.bag_io import read_human_bag
    from hmp_ros.kinematics import HumanModel
    from hmp_ros.optim.experiments import crossing_robot_task
    from hmp_ros.skeleton import KEY_POINT_INDEX

    recording = read_human_bag(bag)
    truth = HumanModel.from_urdf_string(recording.urdf).key_points(recording.states)
    path = truth[30:150, KEY_POINT_INDEX['pelvis']]
    start, goal = crossing_robot_task(path, len(path), length=3.0)
    env = {**os.environ, **ROS_ENV, 'ROS_DOMAIN_ID': os.environ.get('ROS_DOMAIN_ID', str(
        1 + os.getpid() % 100))}
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', *ROS_ENV)})
    replay_dir = out / 'replay'
    predictor = subprocess.Popen(
        [sys.executable, '-m', 'hmp_ros_nodes.predictor_node', '--ros-args',
         '-p', 'rate_hz:=30.0', '-p', 'plan_rate_hz:=10.0'], env=env)
    context = rclpy.Context()
    rclpy.init(context=context)
    stop = threading.Event()
    result = {}
    robot = threading.Thread(target=lambda: result.setdefault(
        'executed', simulated_robot(stop, start, goal, context)), daemon=True)
    robot.start()
    try:
        time.sleep(3.0)   # the predictor loads the network and warms up
        say(f'replaying {bag.name} into the predictor, robot in the loop')
        player = subprocess.run(
            [sys.executable, '-m', 'hmp_ros_nodes.bag_player', '--ros-args',
             '-p', f'bag:={bag}', '-p', 'evaluate:=true', '-p', f'report:={replay_dir}',
             '-p', 'wait_for_subscribers:=1'], env=env, timeout=timeout_s)
        if player.returncode != 0:
            raise SystemExit(f'demo: bag_player failed (exit {player.returncode})')
    finally:
        stop.set()
        robot.join(timeout=5)
        predictor.terminate()
        try:
            predictor.wait(timeout=10)
        except subprocess.TimeoutExpired:
            predictor.kill()
        context.try_shutdown()
    report = json.loads((replay_dir / 'report.json').read_text())
    executed = np.array(result.get('executed', []))
    if len(executed):
        report['live']['robot'] = {
            'start_distance_to_goal': float(np.linalg.norm(start - goal)),
            'final_distance_to_goal': float(np.linalg.norm(executed[-1, :2] - goal)),
        }
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=ROOT / 'out' / 'demo')
    parser.add_argument('--bag', type=Path, default=None,
                        help='bag to replay live (default: the first shipped walk)')
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from hmp_ros.dataset import load_motions
    from hmp_ros.evaluation.closed_loop import format_closed_loop, run_experiment
    from hmp_ros.evaluation.methods import default_model_path
    from hmp_ros.live_evaluation import format_live
    from hmp_ros.evaluation.report import format_table
    from hmp_ros.optim.config import OptimizationConfig
    from hmp_ros.sample_bags import shipped_walking_bags

    started = time.monotonic()
    bags = shipped_walking_bags()
    if not bags:
        raise SystemExit('demo: no shipped walking bags in bags/')
    model = default_model_path()
    if model is None:
        raise SystemExit('demo: the shipped model models/hmp_default.safetensors is missing')
    args.out.mkdir(parents=True, exist_ok=True)

    live = live_replay(args.bag or bags[0], args.out, timeout_s=120)
    say('closed-loop crossing on every shipped walk')
    motions = load_motions(bags, split='all', progress=False)
    closed = run_experiment(motions, model, OptimizationConfig.default(), out_dir=args.out)

    print(f'\nlive replay of {live.get("files", ["?"])[0]}: error [m] by horizon, '
          f'{live["n_windows"]} windows')
    print(format_table(live))
    print(format_live(live))
    if 'robot' in live['live']:
        r = live['live']['robot']
        print(f"robot in the loop: {r['start_distance_to_goal']:.2f} m -> "
              f"{r['final_distance_to_goal']:.2f} m from its goal")
    print('\nclosed-loop crossing (recorded person, simulated robot):')
    print(format_closed_loop(closed))
    report = {'live': live, 'closed_loop': closed, 'wall_time_s': time.monotonic() - started}
    (args.out / 'report.json').write_text(json.dumps(report, indent=2) + '\n')
    say(f'wrote {args.out / "report.json"} and {args.out / "closed_loop_top_view.png"} '
        f'in {report["wall_time_s"]:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
