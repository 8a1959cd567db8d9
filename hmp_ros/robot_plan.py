"""The robot side of the online core: one cycle's jointly optimised robot plan.

:class:`JointPlanner` is the core of the predictor node's planning timer and
never imports rclpy. It reads the person's history from an
:class:`~hmp_ros.online.OnlinePredictor`, keeps the robot's latest state and
goal, and each :meth:`JointPlanner.plan` optimises the person's delta and the
robot trajectory x together (c_H + c_R + c_j, :mod:`hmp_ros.optim`), warm
started from the previous cycle's solution shifted by the frames the history
advanced, under the cycle's time budget. The result is a :class:`RobotPlan`:
one robot configuration per predicted step (the first one the robot's state
now), the human prediction it was planned against, and the predicted
clearance.

When the solve falls back (non-finite values, a failed block) the plan is a
*stopping plan*: every step the robot's current configuration, flagged
``stopped``; a stale plan is never returned. A plan whose predicted clearance
is below the safety distance is returned as the optimiser's best and flagged
``clear=False``.

Robot states come from the caller as configurations q (nq,): for the planar
mobile base of ``config/robot_mobile_base.urdf``, q = (x, y, yaw) from
odometry (:meth:`JointPlanner.configuration_from_pose`). The goal is a
position of the tracked frame (x, y, or x, y, z for an arm's end effector).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np
import torch

from . import state as state_layout
from .online import DEFAULT_PERSON, NS_PER_S, OnlinePredictor, Prediction
from .optim.config import OptimizationConfig
from .optim.problem import HumanTask, MotionProblem, RobotTask
from .optim.solver import WarmStart
from .robot.model import RobotModel

DEFAULT_PLAN_HORIZON = 60      # frames at the model rate (2 s at 30 Hz)
DEFAULT_STATE_TIMEOUT = 0.5    # s: older robot states are not planned from
PLANAR_JOINTS = ('base_x', 'base_y', 'base_yaw')


class PlannerNotReady(RuntimeError):
    """No plan this cycle (no goal, no fresh robot state, not enough history)."""


@dataclass
class RobotState:
    stamp_ns: int
    q: np.ndarray            # (nq,)


@dataclass
class RobotPlan:
    """One cycle's robot plan; step 0 is the robot now, step k at ``stamps_ns[k]``."""

    stamps_ns: np.ndarray            # (T + 1,) int64; [0] the newest human stamp
    q: np.ndarray                    # (T + 1, nq) configurations
    positions: np.ndarray            # (T + 1, 3) tracked frame, metres
    yaws: np.ndarray                 # (T + 1,) heading (planar base: q's yaw), rad
    human: Prediction                # the person's prediction the plan was made against
    min_distance: float              # m: key points to the robot body surface, min over steps
    clear: bool                      # min_distance >= safety distance
    stopped: bool                    # a stopping plan (the solve fell back)
    goal_error: float                # m: last planned position to the goal
    solve_time: float                # s
    predict_time: float              # s
    warm_started: bool
    solver: Dict[str, Any] = field(default_factory=dict)
    reason: str = ''

    @property
    def horizon(self) -> int:
        return int(self.q.shape[0] - 1)


class JointPlanner:
    """Plans the robot around the person of an :class:`OnlinePredictor`.

    ``robot``: the Pinocchio robot (its first tracked frame carries the goal
    and the body radius); ``config``: the optimisation settings (default: the
    predictor's); ``horizon``: planned steps at the model rate;
    ``state_timeout``: seconds after which a robot state is stale.
    """

    def __init__(self, online: OnlinePredictor, robot: RobotModel,
                 config: Optional[OptimizationConfig] = None,
                 horizon: int = DEFAULT_PLAN_HORIZON, frame: Optional[str] = None,
                 state_timeout: float = DEFAULT_STATE_TIMEOUT, person: str = DEFAULT_PERSON):
        if not isinstance(online, OnlinePredictor):
            raise TypeError('online must be an OnlinePredictor')
        if not isinstance(robot, RobotModel):
            raise TypeError('robot must be a RobotModel')
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) \
                or not 2 <= int(horizon) <= 240:
            raise ValueError(f'plan horizon must be 2..240 frames, got {horizon!r}')
        if not (isinstance(state_timeout, (int, float)) and math.isfinite(state_timeout)
                and state_timeout > 0):
            raise ValueError(f'state_timeout must be positive seconds, got {state_timeout!r}')
        self.online = online
        self.robot = robot
        self.config = config if config is not None else online.config
        self.horizon = int(horizon)
        self.frame = frame or robot.frames[0]
        if self.frame not in robot.frames:
            raise ValueError(f'frame {self.frame!r} is not tracked by the robot model '
                             f'(tracked: {list(robot.frames)})')
        self.radius = robot.frame_radius(self.frame)
        self.state_timeout_ns = int(state_timeout * NS_PER_S)
        self.person = person
        self.planar = tuple(robot.joint_names) == PLANAR_JOINTS
        self._state: Optional[RobotState] = None
        self._goal: Optional[np.ndarray] = None
        self._warm = WarmStart()
        self._warm_stamp: Optional[int] = None
        self.plans = 0
        self.stops = 0

    # ----------------------------------------------------------------- input
    def configuration_from_pose(self, position: Sequence[float], yaw: float) -> np.ndarray:
        """q of a planar base at (x, y) with heading ``yaw``; only for the planar base."""
        if not self.planar:
            raise ValueError(f'robot {self.robot.name!r} is not the planar base '
                             f'({", ".join(PLANAR_JOINTS)}); give its joint configuration')
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        q = np.array([p[0], p[1], float(yaw)])
        if not np.all(np.isfinite(q)):
            raise ValueError('robot pose must be finite')
        return q

    def set_state(self, stamp_ns: int, q) -> None:
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (self.robot.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f'robot state must be {self.robot.nq} finite values, got {q!r}')
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)):
            raise ValueError(f'stamp must be integer nanoseconds, got {stamp_ns!r}')
        if self._state is not None and self.planar:
            # Odometry yaw wraps at +-pi; the plan's yaw is continuous.
            q[2] = self._state.q[2] + math.remainder(q[2] - self._state.q[2], 2 * math.pi)
        self._state = RobotState(int(stamp_ns), q)

    def set_goal(self, position) -> bool:
        """Goal of the tracked frame (2 or 3 values, metres); None clears it.

        Returns True when the goal changed (by more than 1 mm): only then is the
        warm start dropped, so a goal that is re-sent every cycle costs nothing.
        """
        if position is None:
            changed = self._goal is not None
            self._goal = None
        else:
            goal = np.asarray(position, dtype=np.float64).reshape(-1)
            if goal.size not in (2, 3) or not np.all(np.isfinite(goal)):
                raise ValueError(f'robot goal must be 2 or 3 finite values, got {position!r}')
            if self.planar:
                goal = goal[:2]
            changed = self._goal is None or self._goal.shape != goal.shape \
                or float(np.abs(self._goal - goal).max()) > 1e-3
            self._goal = goal
        if changed:
            self._warm.reset()
            self._warm_stamp = None
        return changed

    @property
    def goal(self) -> Optional[np.ndarray]:
        return None if self._goal is None else self._goal.copy()

    @property
    def state(self) -> Optional[RobotState]:
        return self._state

    def ready(self, now_ns: int) -> Tuple[bool, str]:
        """(True, '') when a plan can be made at ``now_ns``, else (False, why)."""
        if self._goal is None:
            return False, 'no robot goal'
        if self._state is None:
            return False, 'no robot state yet'
        age = (int(now_ns) - self._state.stamp_ns) / NS_PER_S
        if age > self.state_timeout_ns / NS_PER_S:
            return False, f'robot state is {age:.2f} s old (limit {self.state_timeout_ns / NS_PER_S:g} s)'
        if not self.online.ready(self.person):
            return False, 'waiting for the person\'s history'
        return True, ''

    # --------------------------------------------------------------- planning
    def plan(self, now_ns: int, budget: Optional[float] = None) -> RobotPlan:
        """Optimise the robot plan (and the person's delta) for this cycle.

        ``budget``: seconds for the solve (default: the config's wall time).
        Raises :class:`PlannerNotReady` when :meth:`ready` is False.
        """
        ok, why = self.ready(now_ns)
        if not ok:
            raise PlannerNotReady(why)
        grid, history_urdf = self.online.history(self.person)
        newest = int(grid[-1])
        state, goal = self._state, self._goal
        online, predictor, human = self.online, self.online.predictor, self.online.human
        horizon = self.horizon
        history = state_layout.urdf_to_expmap(history_urdf, time_axis=0)
        dtype = predictor.dtype

        start = time.perf_counter()
        rollout = predictor.prepare(history)
        network = rollout.predict(horizon).detach()
        predict_time = time.perf_counter() - start

        def key_points_fn(states: torch.Tensor) -> torch.Tensor:
            return human.torch_key_points(states, 'expmap')

        with torch.no_grad():
            start_points = key_points_fn(torch.as_tensor(history[-1:], dtype=dtype))[0]
        human_goal = online.goal(self.person)
        task = HumanTask(rollout, key_points_fn, horizon,
                         goal=human_goal if online.optimise else None,
                         goal_index=online.goal_key_index(self.person),
                         start_points=start_points, batched=True, reference_states=network)
        task.rollout_seconds = predict_time
        robot_task = RobotTask(self.robot, state.q, goal=goal, frame=self.frame,
                               step_time=1.0 / online.rate)
        config = self.config if budget is None else self.config.with_solver(wall_time=budget)
        problem = MotionProblem(config, task, robot_task, scene=online.scene, dtype=dtype)
        init, warm_started = None, False
        if self._warm.available and self._warm_stamp is not None:
            self._warm.shift = max(0, int(round((newest - self._warm_stamp) / online.frame_ns)))
            init = self._warm.initial(horizon, torch.as_tensor(state.q, dtype=dtype))
            if init is not None and init['x'].shape[0] == horizon:
                # Plan from where the robot is: move the shifted plan by the tracking error.
                offset = torch.as_tensor(state.q, dtype=dtype) - init['x'][0]
                fade = torch.linspace(1.0, 0.0, horizon, dtype=dtype)[:, None]
                init['x'] = init['x'] + fade * offset
                warm_started = True
            else:
                init = None
        start = time.perf_counter()
        result = problem.solve(init)
        solve_time = time.perf_counter() - start

        stamps = newest + np.round(np.arange(horizon + 1) * online.frame_ns).astype(np.int64)
        # A fall-back (non-finite values) or no step within the budget: the plan is
        # unchecked, so the robot stops where it is.
        stopped = bool(result.failed)
        if stopped:
            if result.fell_back:
                self._warm.reset()
                self._warm_stamp = None
            self.stops += 1
            q = np.repeat(state.q[None], horizon + 1, axis=0)
            human_states = network.to(torch.float64)
        else:
            self._warm.update(result.variables)
            self._warm_stamp = newest
            x = result.variables['x'].detach().double().numpy()
            q = np.concatenate((state.q[None], x), axis=0)
            human_states = result.aux['states'].detach().to(torch.float64)
        self.plans += 1
        with torch.no_grad():
            points = human.torch_key_points(human_states, 'expmap').numpy()
        positions = self.robot.positions(q)[:, self.robot.frames.index(self.frame)]
        yaws = q[:, 2] if self.planar else np.zeros(len(q))
        diff = points[:, :, :2] - positions[1:, None, :2]
        min_distance = float(np.linalg.norm(diff, axis=-1).min()) - self.radius
        goal_error = float(np.linalg.norm(positions[-1, :goal.size] - goal))
        network_urdf = state_layout.expmap_to_urdf(network.double().numpy())
        prediction = Prediction(
            self.person, stamps[1:], state_layout.expmap_to_urdf(human_states.numpy()), points,
            optimised=not stopped, fell_back=stopped, solve_time=solve_time,
            predict_time=predict_time, last_stamp_ns=newest, rate=online.rate,
            age=(int(now_ns) - newest) / NS_PER_S, warm_started=warm_started,
            solver=result.summary(), reason='joint plan' if not stopped else
            (f'solver fell back: {result.reason}' if result.fell_back
             else f'no progress within the budget: {result.reason}'),
            network_states_urdf=network_urdf)
        return RobotPlan(stamps, q, positions, yaws, prediction, min_distance,
                         min_distance >= self.config.safety_distance, stopped, goal_error,
                         solve_time, predict_time, warm_started, result.summary(),
                         (result.reason if result.fell_back
                          else f'no progress within the budget: {result.reason}') if stopped else '')

