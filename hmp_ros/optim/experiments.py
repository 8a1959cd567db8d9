"""Per-window cores of the paper's experiments (no I/O; ``hmp evaluate`` wires them).

Conventions shared by all functions:

* ``rollout(delta) -> states``: delta (T, 66) -> predicted exp-map states
  (T, 66), differentiable w.r.t. delta (e.g. a ``MotionPredictor.predict``
  bound to one history). T is the horizon of the call.
* ``key_points_fn(states) -> (T, 9, 3)`` key points in
  :data:`hmp_ros.skeleton.KEY_POINTS` order (e.g. ``HumanModel.torch_key_points``).
* ``current_state`` (66,), optional: the last observed exp-map state. Its key
  points anchor the arc lengths of the obstacle terms and the path lengths.
* ``config``: an :class:`~.config.OptimizationConfig`.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np
import torch

from hmp_ros.robot.model import RobotModel
from hmp_ros.scene.primitives import Scene
from hmp_ros.skeleton import KEY_POINT_INDEX

from .config import OptimizationConfig
from .problem import HumanTask, KeyPointsFn, MotionProblem, RobotTask, Rollout
from .solver import SolveResult, Variables

PELVIS = KEY_POINT_INDEX['pelvis']


def _start_points(key_points_fn: KeyPointsFn, current_state) -> Optional[torch.Tensor]:
    if current_state is None:
        return None
    state = torch.as_tensor(current_state).detach().reshape(1, -1)
    with torch.no_grad():
        return key_points_fn(state)[0].clone()


def _goal_weights_only(config: OptimizationConfig) -> OptimizationConfig:
    return config.with_weights(obstacle=0.0, robot_goal=0.0, robot_obstacle=0.0,
                               robot_smoothness=0.0, human_robot=0.0,
                               robot_velocity=0.0)


def optimize_goal(rollout: Rollout, key_points_fn: KeyPointsFn, goal_point, key_index: int,
                  horizon: int, config: OptimizationConfig, *, current_state=None,
                  init: Optional[Variables] = None, dtype: Optional[torch.dtype] = None
                  ) -> Tuple[torch.Tensor, SolveResult]:
    """Goal-informed prediction (Table I): lambda_1 c_c + lambda_2 c_g.

    Returns the optimised states (T, 66), detached, and the solver result
    (``result.variables['delta']`` is the control; pass it to a
    :class:`~.solver.WarmStart` to seed the next cycle, or as ``init``).
    """
    human = HumanTask(rollout, key_points_fn, horizon, goal=goal_point, goal_index=key_index,
                      start_points=_start_points(key_points_fn, current_state))
    problem = MotionProblem(_goal_weights_only(config), human, dtype=dtype)
    result = problem.solve(init)
    return result.aux['states'], result


def optimize_goal_obstacle(rollout: Rollout, key_points_fn: KeyPointsFn, goal_point,
                           key_index: int, scene: Scene, horizon: int,
                           config: OptimizationConfig, *, current_state=None,
                           init: Optional[Variables] = None, dtype: Optional[torch.dtype] = None
                           ) -> Tuple[torch.Tensor, SolveResult]:
    """Goal and obstacle objectives (Table II): lambda_1 c_c + lambda_2 c_g + lambda_3 c_o,
    the obstacle term over all 9 key points against ``scene``."""
    human = HumanTask(rollout, key_points_fn, horizon, goal=goal_point, goal_index=key_index,
                      start_points=_start_points(key_points_fn, current_state))
    cfg = config.with_weights(robot_goal=0.0, robot_obstacle=0.0, robot_smoothness=0.0,
                              human_robot=0.0, robot_velocity=0.0)
    problem = MotionProblem(cfg, human, scene=scene, dtype=dtype)
    result = problem.solve(init)
    return result.aux['states'], result


def interpolation_baseline(wrist_start, goal, horizon: int):
    """Straight line in time from the current wrist position to the goal:
    (T, 3) with step t = start + t/T (goal - start), t = 1..T (so the last is the goal).
    numpy in, numpy out; tensors stay tensors."""
    if horizon < 1:
        raise ValueError(f'horizon must be positive, got {horizon}')
    is_tensor = torch.is_tensor(wrist_start)
    start = np.asarray(wrist_start.detach().cpu() if is_tensor else wrist_start, dtype=np.float64).reshape(3)
    end = np.asarray(goal.detach().cpu() if torch.is_tensor(goal) else goal, dtype=np.float64).reshape(3)
    s = np.arange(1, horizon + 1, dtype=np.float64)[:, None] / horizon
    path = start[None] + s * (end - start)[None]
    return torch.as_tensor(path, dtype=wrist_start.dtype) if is_tensor else path


def collision_fraction(key_points, scene: Scene) -> float:
    """Fraction of the key-point positions (..., 3) strictly inside the scene's obstacles."""
    pts = np.asarray(key_points.detach().cpu() if torch.is_tensor(key_points) else key_points,
                     dtype=np.float64).reshape(-1, 3)
    return float(scene.inside(pts).mean()) if len(scene) else 0.0


def path_length(points: np.ndarray, start: Optional[np.ndarray] = None) -> float:
    """Length of the x-y polyline through ``points`` (T, 2+), from ``start`` if given."""
    pts = np.asarray(points, dtype=np.float64)[:, :2]
    if start is not None:
        pts = np.concatenate((np.asarray(start, dtype=np.float64).reshape(1, -1)[:, :2], pts), axis=0)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def crossing_robot_task(human_xy, horizon: int, length: float = 3.0,
                        crossing_step: Optional[int] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Start and goal (x, y) of a robot whose straight, constant-speed path
    crosses the human's path perpendicularly where the human is at
    ``crossing_step`` (default T // 2), at that same step: a collision course.

    ``human_xy`` (T, 2+) is the human's (unoptimised) path; ``length`` the
    robot's start-goal distance in metres.
    """
    path = np.asarray(human_xy, dtype=np.float64)[:, :2]
    if path.shape[0] != horizon:
        raise ValueError(f'human path has {path.shape[0]} steps, horizon is {horizon}')
    k = horizon // 2 if crossing_step is None else int(crossing_step)
    if not 1 <= k <= horizon:
        raise ValueError(f'crossing_step must be in 1..{horizon}, got {k}')
    heading = path[-1] - path[0]
    if np.linalg.norm(heading) < 1e-6:
        heading = np.array([1.0, 0.0])
    heading /= np.linalg.norm(heading)
    across = np.array([-heading[1], heading[0]])
    crossing = path[k - 1]
    # robot at step t of a straight line start -> goal: start + t/T (goal - start)
    start = crossing - (k / horizon) * length * across
    goal = start + length * across
    return start, goal


def plan_crossing(rollout: Rollout, key_points_fn: KeyPointsFn, human_goal, robot: RobotModel,
                  robot_start, robot_goal, horizon: int, config: OptimizationConfig,
                  joint: bool = True, *, current_state=None, robot_frame: Optional[str] = None,
                  scene: Optional[Scene] = None, init: Optional[Variables] = None,
                  dtype: Optional[torch.dtype] = None, batched: Optional[bool] = None
                  ) -> Dict[str, Any]:
    """Joint human-robot planning of the crossing experiment.

    The human (delta) and the robot (x) are optimised together with the
    human goal on the pelvis (``human_goal``: 2 values for x-y, or 3), the
    robot goal on ``robot_frame`` (default the model's first frame; 2 or 3
    values), robot smoothness, and, with ``joint=True``, the human-robot
    term c_j (lambda_7). ``joint=False`` runs the same problem with
    lambda_7 = 0: each agent heads for its goal ignoring the other. Both start
    from delta = 0 and the robot's straight line. ``robot_start`` is the
    robot's configuration (nq,).

    ``scene`` adds the obstacle terms for both agents (c_o, c_Ro). ``batched``:
    the rollout takes a batch of delta (default: True for a
    :class:`~hmp_ros.model.predictor.PreparedRollout`).

    Returns a dict with ``human_states`` (T, 66), ``human_points`` (T, 9, 3),
    ``robot_trajectory`` (T, nq), ``robot_points`` (T, 3), ``robot_initial``
    (the straight line), ``result`` (SolveResult), with a scene
    ``robot_scene_clearance`` (FCL distance of the robot bodies to the
    obstacles, min over steps) and ``human_collision_fraction``, and the
    metrics (metres):

    * ``min_distance``: min over steps and the 9 human key points of their
      distance (x-y when ``config.human_robot.planar``) to the robot frame,
      minus the robot body radius: the clearance to the robot's surface;
    * ``collision``: ``min_distance < config.safety_distance``;
    * ``human_path_increase``: x-y length of the pelvis path (from the
      current pelvis when ``current_state`` is given, else from the first
      predicted step) minus the straight start-goal distance;
    * ``robot_path_increase``: the same for the robot frame from its start;
    * ``human_goal_error`` / ``robot_goal_error``: distance of the last
      pelvis / robot frame position to its goal (over the goal's dims).
    """
    if batched is None:
        from hmp_ros.model.predictor import PreparedRollout
        batched = isinstance(rollout, PreparedRollout)
    start_points = _start_points(key_points_fn, current_state)
    human = HumanTask(rollout, key_points_fn, horizon, goal=human_goal, goal_index=PELVIS,
                      start_points=start_points, batched=batched)
    task = RobotTask(robot, robot_start, goal=robot_goal, frame=robot_frame)
    cfg = config if joint else config.with_weights(human_robot=0.0)
    problem = MotionProblem(cfg, human, task, scene=scene, dtype=dtype)
    result = problem.solve(init)

    states = result.aux['states']
    points = result.aux['key_points'].detach().double().numpy()
    robot_points = result.aux['robot_points'].detach().double().numpy()
    x = result.variables['x'].detach().double().numpy()
    metrics = crossing_metrics(points, robot_points, human_goal, robot_goal, task.radius,
                               task.start_position(), config,
                               None if start_points is None else start_points.double().numpy())
    out = {'human_states': states, 'human_points': points, 'robot_trajectory': x,
           'robot_points': robot_points, 'robot_initial': task.straight_line(horizon),
           'result': result, **metrics}
    if scene is not None and len(scene):
        out['robot_scene_clearance'] = float(robot.trajectory_clearance(x, scene).min())
        out['human_collision_fraction'] = collision_fraction(points, scene)
    return out


def crossing_metrics(human_points, robot_points, human_goal, robot_goal, robot_radius: float,
                     robot_start_point, config: OptimizationConfig,
                     human_start_points=None) -> Dict[str, Any]:
    """The crossing metrics of :func:`plan_crossing` for given trajectories
    (usable on unoptimised or ground-truth paths too)."""
    hp = np.asarray(human_points, dtype=np.float64)
    rp = np.asarray(robot_points, dtype=np.float64).reshape(hp.shape[0], -1, 3)
    diff = hp[:, :, None, :] - rp[:, None, :, :]
    if config.human_robot.planar:
        diff = diff[..., :2]
    min_distance = float(np.linalg.norm(diff, axis=-1).min()) - robot_radius
    pelvis = hp[:, PELVIS]
    h_start = pelvis[0] if human_start_points is None else np.asarray(human_start_points)[PELVIS]
    hg = np.asarray(human_goal, dtype=np.float64).reshape(-1)
    rg = np.asarray(robot_goal, dtype=np.float64).reshape(-1)
    r_start = np.asarray(robot_start_point, dtype=np.float64).reshape(3)
    r_path = rp[:, 0]
    return {
        'min_distance': min_distance,
        'collision': bool(min_distance < config.safety_distance),
        'human_path_increase': path_length(pelvis, None if human_start_points is None else h_start)
        - float(np.linalg.norm(hg[:2] - h_start[:2])),
        'robot_path_increase': path_length(r_path, r_start) - float(np.linalg.norm(rg[:2] - r_start[:2])),
        'human_goal_error': float(np.linalg.norm(pelvis[-1, :hg.size] - hg)),
        'robot_goal_error': float(np.linalg.norm(r_path[-1, :rg.size] - rg)),
    }
