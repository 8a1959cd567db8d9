"""Closed-loop crossing with a recorded person (``hmp evaluate --experiment closed_loop``).

The recorded person walks as recorded: they cannot react. A simulated robot
starts beside their path with its goal on the other side, placed so that its
straight, constant-speed line would meet them (:func:`crossing_robot_task`
on the person's true path). The person's frames are fed to an
:class:`~hmp_ros.online.OnlinePredictor` at their recorded times; every
planning cycle the :class:`~hmp_ros.robot_plan.JointPlanner` plans from the
robot's simulated state, and until the next cycle the robot moves along the
latest plan (ideal tracking). Before the person's first second is buffered
the robot waits at its start.

Scored against the person's *true* key points: collisions (frames where a key
point comes within robot radius + safety distance of the robot's actual
position), the minimum distance (to the robot's surface), the time to reach
the goal, and the planning cycle times.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional

import numpy as np

from ..kinematics import HumanModel
from ..online import NS_PER_S, OnlinePredictor
from ..optim.experiments import crossing_robot_task
from ..robot_plan import JointPlanner
from ..skeleton import KEY_POINT_INDEX

GOAL_TOLERANCE = 0.1   # m: the robot has arrived


@dataclass
class ClosedLoopRun:
    robot_q: np.ndarray           # (N, nq) actual robot configuration per person frame
    robot_positions: np.ndarray   # (N, 3)
    truth_points: np.ndarray      # (N, 9, 3)
    plans: List[Any]              # RobotPlan of every cycle
    plan_frames: List[int]        # person frame index at which each plan was made
    start: np.ndarray
    goal: np.ndarray
    metrics: Dict[str, Any]


def run_closed_loop(stamps_ns: np.ndarray, states_urdf: np.ndarray, human: HumanModel,
                    planner: JointPlanner, plan_rate_hz: float = 10.0, crossing_s: float = 2.0,
                    length: float = 3.0, budget: Optional[float] = None) -> ClosedLoopRun:
    """Play one recording through ``planner`` with a simulated robot; see the module doc.

    The robot's straight line crosses the person's true path ``crossing_s``
    seconds after the person's first second (when planning starts), at the
    middle of a ``length`` metre line.
    """
    online: OnlinePredictor = planner.online
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    states_urdf = np.asarray(states_urdf, dtype=np.float64)
    truth = human.key_points(states_urdf)
    rate = online.rate
    first_plan = int(round(online.window_ns / NS_PER_S * rate))
    cross = min(len(states_urdf) - 1, first_plan + int(round(crossing_s * rate)))
    span = 2 * (cross - first_plan)
    pelvis = truth[:, KEY_POINT_INDEX['pelvis']]
    path = pelvis[first_plan:first_plan + span]
    if len(path) < span or span < 2:
        raise ValueError('recording too short for the crossing set-up')
    start_xy, goal_xy = crossing_robot_task(path, span, length=length)
    heading = float(np.arctan2(*(goal_xy - start_xy)[::-1]))
    q = planner.configuration_from_pose(start_xy, heading)
    planner.set_goal(goal_xy)
    period = max(1, int(round(rate / plan_rate_hz)))
    online.reset()
    robot_q, plans, plan_frames = [], [], []
    current_plan, plan_frame = None, 0
    for i, (stamp, state) in enumerate(zip(stamps_ns, states_urdf)):
        if current_plan is not None:
            k = min(i - plan_frame, current_plan.horizon)
            q = current_plan.q[k].copy()
        online.add(int(stamp), state)
        planner.set_state(int(stamp), q)
        if i >= first_plan and (i - first_plan) % period == 0 and planner.ready(int(stamp))[0]:
            current_plan = planner.plan(int(stamp), budget)
            plan_frame = i
            plans.append(current_plan)
            plan_frames.append(i)
        robot_q.append(q.copy())
    robot_q = np.asarray(robot_q)
    positions = planner.robot.positions(robot_q)[:, planner.robot.frames.index(planner.frame)]
    return ClosedLoopRun(robot_q, positions, truth, plans, plan_frames, start_xy, goal_xy,
                         closed_loop_metrics(positions, truth, planner, goal_xy, stamps_ns, plans))


def closed_loop_metrics(positions: np.ndarray, truth: np.ndarray, planner: JointPlanner,
                        goal, stamps_ns, plans) -> Dict[str, Any]:
    diff = truth[:, :, :2] - positions[:, None, :2]
    clearance = np.linalg.norm(diff, axis=-1).min(axis=1) - planner.radius   # (N,)
    safety = planner.config.safety_distance
    goal = np.asarray(goal, dtype=np.float64)
    to_goal = np.linalg.norm(positions[:, :2] - goal[None, :2], axis=1)
    arrived = np.flatnonzero(to_goal < GOAL_TOLERANCE)
    cycle = np.array([p.solve_time + p.predict_time for p in plans]) * 1e3
    return {
        'collision_frames': int((clearance < safety).sum()),
        'collision': bool((clearance < safety).any()),
        'min_distance': float(clearance.min()),
        'start_distance_to_goal': float(to_goal[0]),
        'final_distance_to_goal': float(to_goal[-1]),
        'time_to_goal_s': None if len(arrived) == 0 else
        float((stamps_ns[arrived[0]] - stamps_ns[0]) / NS_PER_S),
        'plans': len(plans),
        'stops': int(sum(p.stopped for p in plans)),
        'not_clear': int(sum(not p.clear for p in plans)),
        'cycle_ms': {'p50': float(np.percentile(cycle, 50)) if len(cycle) else None,
                     'p95': float(np.percentile(cycle, 95)) if len(cycle) else None,
                     'max': float(cycle.max()) if len(cycle) else None},
        'safety_distance': safety,
        'robot_radius': planner.radius,
    }


def run_experiment(motions, checkpoint, config, plan_rate_hz: float = 10.0,
                   horizon: int = 60, budget: float = 0.08, max_windows: Optional[int] = None,
                   out_dir=None) -> Dict[str, Any]:
    """``hmp evaluate --experiment closed_loop``: every walking clip (at most
    ``max_windows``) played through the predictor and planner; a report dict
    and, with ``out_dir``, a top-view picture of the first clips."""
    import time

    from ..resources import config_path
    from ..robot.model import RobotModel

    walks = [m for m in motions if m.content in ('walk', 'walk-turn-left', 'walk-turn-right')]
    if max_windows is not None:
        walks = walks[:max_windows]
    if not walks:
        raise ValueError('closed_loop needs walking clips (walk, walk-turn-left/right)')
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    clips, runs = [], []
    started = time.perf_counter()
    for motion in walks:
        online = OnlinePredictor.from_checkpoint(checkpoint, human=motion.model, config=config)
        planner = JointPlanner(online, robot, config, horizon=horizon)
        stamps = np.round(np.arange(len(motion)) * NS_PER_S / motion.rate).astype(np.int64)
        try:
            run = run_closed_loop(stamps, motion.states, motion.model, planner, plan_rate_hz,
                                  budget=budget)
        except ValueError as err:   # too short a clip
            clips.append({'file': motion.name, 'skipped': str(err)})
            continue
        runs.append((motion.name, run))
        clips.append({'file': motion.name, **run.metrics})
    scored = [c for c in clips if 'skipped' not in c]
    cycles = [p.solve_time + p.predict_time for _, r in runs for p in r.plans]
    summary = {
        'clips': len(scored),
        'collisions': int(sum(c['collision'] for c in scored)),
        'min_distance': float(min(c['min_distance'] for c in scored)) if scored else None,
        'closer_to_goal': int(sum(c['final_distance_to_goal'] < c['start_distance_to_goal']
                                  for c in scored)),
        'reached_goal': int(sum(c['time_to_goal_s'] is not None for c in scored)),
        'stops': int(sum(c['stops'] for c in scored)),
        'cycle_ms': {k: float(np.percentile(np.array(cycles) * 1e3, q)) if cycles else None
                     for k, q in (('p50', 50), ('p95', 95), ('max', 100))},
    }
    report = {'experiment': 'closed_loop', 'files': [m.name for m in walks],
              'n_windows': len(scored), 'plan_rate_hz': plan_rate_hz, 'plan_horizon': horizon,
              'budget_s': budget, 'summary': summary, 'clips': clips,
              'wall_time_s': time.perf_counter() - started}
    if out_dir is not None and runs:
        plot_closed_loop(runs[:4], out_dir)
    return report


def format_closed_loop(report: Dict[str, Any]) -> str:
    rows = [f"{'clip':<36} {'collide':>7} {'min d [m]':>9} {'goal d0':>7} {'goal d':>7} "
            f"{'t goal [s]':>10} {'p95 [ms]':>8}"]
    for c in report['clips']:
        if 'skipped' in c:
            rows.append(f"{c['file']:<36} skipped: {c['skipped']}")
            continue
        t = '-' if c['time_to_goal_s'] is None else f"{c['time_to_goal_s']:.1f}"
        rows.append(f"{c['file']:<36} {str(c['collision']):>7} {c['min_distance']:>9.3f} "
                    f"{c['start_distance_to_goal']:>7.2f} {c['final_distance_to_goal']:>7.2f} "
                    f"{t:>10} {c['cycle_ms']['p95']:>8.1f}")
    s = report['summary']
    rows.append(f"all {s['clips']} clips: {s['collisions']} with a collision, min distance "
                f"{s['min_distance']:.3f} m, {s['closer_to_goal']} closer to the goal, "
                f"{s['stops']} stopping plans, cycle p50 {s['cycle_ms']['p50']:.1f} ms, "
                f"p95 {s['cycle_ms']['p95']:.1f} ms")
    return '\n'.join(rows)


def plot_closed_loop(runs, out_dir) -> None:
    """Top views: the person's true path, predicted paths at a few cycles, the
    robot's planned paths at those cycles and its executed path."""
    from pathlib import Path

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    pelvis = KEY_POINT_INDEX['pelvis']
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 5), squeeze=False)
    for ax, (name, run) in zip(axes[0], runs):
        truth = run.truth_points[:, pelvis]
        ax.plot(truth[:, 0], truth[:, 1], 'k-', lw=2, label='person (true)')
        picks = run.plans[::max(1, len(run.plans) // 4)][:4]
        for k, plan in enumerate(picks):
            hp = plan.human.key_points[:, pelvis]
            ax.plot(hp[:, 0], hp[:, 1], '--', color='tab:orange', lw=1,
                    label='person (predicted)' if k == 0 else None)
            ax.plot(plan.positions[:, 0], plan.positions[:, 1], ':', color='tab:blue', lw=1,
                    label='robot (planned)' if k == 0 else None)
        ax.plot(run.robot_positions[:, 0], run.robot_positions[:, 1], '-', color='tab:blue', lw=2,
                label='robot (executed)')
        ax.plot(*run.start, 'bo')
        ax.plot(*run.goal, 'b*', ms=12, label='robot goal')
        ax.set_aspect('equal')
        ax.set_title(name, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=7, loc='best')
    fig.tight_layout()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / 'closed_loop_top_view.png', dpi=110)
    plt.close(fig)
