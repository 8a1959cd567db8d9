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
