"""The robot side of the online core: one cycle's jointly optimised robot plan.

:class:`JointPlanner` is the core of the predictor node's planning timer and
never imports rclpy. It reads the person's history from an
:class:`~hmp_ros.online.OnlinePredictor`, keeps the robot's latest state and
goal, and each :meth:`JointPlanner.plan` optimises the person's delta and the
robot trajectory x together (c_H + c_R + c_j, :mod:`hmp_ros.optim`), warm
started from the previous cycle's solution shifted by the frames the history
advanced, under the cycle's time budget. When the robot yields (the person's
share of c_j is 0, the default) that is the person's own solve first, handed
out at once (``on_human``), then the robot's against it; otherwise block
rounds of the joint problem. The result is a :class:`RobotPlan`:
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
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from . import state as state_layout
from .goal_error import end_of_horizon_goal_error
from .model.predictor import PreparedRollout
from .online import DEFAULT_PERSON, NS_PER_S, OnlinePredictor, Prediction
from .optim.config import OptimizationConfig
from .optim.problem import HumanTask, MotionProblem, RobotTask, observed_base_travel
from .optim.solver import WarmStart
from .robot.model import RobotModel
from .skeleton import STATE_DIM

DEFAULT_PLAN_HORIZON = 60      # frames at the model rate (2 s at 30 Hz)
DEFAULT_STATE_TIMEOUT = 0.5    # s: older robot states are not planned from
PLANAR_JOINTS = ('base_x', 'base_y', 'base_yaw')
# Person-first planning: the person's solve gets this share of the solves' budget,
# the robot's solve all that is left.
PERSON_BUDGET_SHARE = 0.6
# The least share of a plan's budget left to the solves when the prediction
# took more (the solve needs its first linearisation to plan at all).
MIN_SOLVE_SHARE = 0.25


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
    # the robot solve's summary (SolveResult.summary; the joint solve's where the
    # person shares c_j), with 'budget': the seconds that solve was given (None:
    # no limit)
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
    def plan(self, now_ns: int, budget: Optional[float] = None,
             on_human: Optional[Callable[[Prediction, List[Prediction]], None]] = None,
             late_stamps: Sequence[int] = ()) -> RobotPlan:
        """Optimise the robot plan (and the person's delta) for this cycle.

        ``budget``: seconds for the whole plan, the network's prediction and the
        solves (default: the config's wall time; None: no limit). The solves
        get what the prediction leaves, at least :data:`MIN_SOLVE_SHARE` of it.
        ``on_human(prediction, late)``: called with the person's prediction as
        soon as it is final, before the robot's solve when the person does not
        yield to the robot (``human_robot.human_share`` 0, the default: their
        prediction then does not depend on the plan), so that a caller can
        publish it without waiting for the robot. ``late`` holds the answers
        (the online horizon) for ``late_stamps``, earlier frames of the person
        still owed an answer (:meth:`OnlinePredictor.late_stamps`), oldest
        first, as the online predictor's ``late_answer_mode`` makes them
        (:mod:`hmp_ros.late_answers`): continued from the person's prediction, or
        from their own histories in the same network pass as the plan's own.
        Raises :class:`PlannerNotReady` when :meth:`ready` is False.
        """
        ok, why = self.ready(now_ns)
        if not ok:
            raise PlannerNotReady(why)
        start = time.perf_counter()
        cycle = self._begin(now_ns, late_stamps)
        budget = self.config.solver.wall_time if budget is None else budget
        if budget is not None:
            # The plan's budget is the cycle's: the prediction's time comes off it.
            budget = max(budget - (time.perf_counter() - start), MIN_SOLVE_SHARE * budget)
        config = self.config.with_solver(wall_time=budget)
        init = self._warm_init(cycle)
        handed = None if on_human is None else (lambda human: on_human(
            human, cycle.late + self.online.continued_answers(human, cycle.continued, now_ns)))
        if self.config.human_robot.human_share == 0:
            human, result, solve_time, rows, robot_budget = self._plan_person_first(
                cycle, config, init, handed)
        else:
            human, result, solve_time = self._plan_jointly(cycle, config, init)
            rows, robot_budget = None, config.solver.wall_time
            if handed is not None:
                handed(human)
        plan = self._finish(cycle, result, human, solve_time, init is not None, rows)
        plan.solver['budget'] = robot_budget
        return plan

    def _begin(self, now_ns: int, late_stamps: Sequence[int] = ()) -> '_Cycle':
        """The cycle's inputs, the network's own prediction over the plan horizon
        and, in the same pass, its predictions of the late frames."""
        grid, history_urdf = self.online.history(self.person)
        online, predictor, human = self.online, self.online.predictor, self.online.human
        history = state_layout.urdf_to_expmap(history_urdf, time_axis=0)
        dtype = predictor.dtype
        start = time.perf_counter()
        late: List[Prediction] = []
        # With late_answers 'continued' most late frames take the person's prediction
        # once it is final (OnlinePredictor.continued_answers), not rows of this pass.
        continued, late_stamps = online.split_late_stamps(late_stamps, int(grid[-1]))
        ends, late_histories = online.histories_at([(self.person, int(s)) for s in late_stamps])
        deltas = online.late_deltas(ends)
        rollout = PreparedRollout(predictor, history, companions=late_histories)
        length = max(self.horizon, online.horizon)
        if ends:
            # Their rows (with the newest solve's delta where they carry one, and
            # without) beside the person's own zero row, in the same decoder pass.
            with torch.no_grad():
                own, late_states = rollout.rollout_with_companions(
                    torch.zeros(1, length, STATE_DIM), online.late_rows(deltas, length))
            network = own[0]
        else:
            network = rollout.predict(length)
        network = network[:self.horizon].detach()
        predict_time = time.perf_counter() - start
        if ends:
            late = online.late_answers(ends, deltas, late_states, predict_time, now_ns)

        def key_points_fn(states: torch.Tensor) -> torch.Tensor:
            return human.torch_key_points(states, 'expmap')

        with torch.no_grad():
            start_points = key_points_fn(torch.as_tensor(history[-1:], dtype=dtype))[0]
            network_points = key_points_fn(network)
        human_goal = online.goal(self.person) if online.optimise else None
        task = HumanTask(rollout, key_points_fn, self.horizon, goal=human_goal,
                         goal_index=online.goal_key_index(self.person),
                         start_points=start_points, batched=True, reference_states=network,
                         reference_key_points=network_points,
                         base_travel=float(observed_base_travel(history)))
        task.rollout_seconds = predict_time
        robot_task = RobotTask(self.robot, self._state.q, goal=self._goal, frame=self.frame,
                               step_time=1.0 / online.rate)
        return _Cycle(int(now_ns), int(grid[-1]), self._state, self._goal, task, robot_task,
                      network, network_points, predict_time, late, continued)

    def _warm_init(self, cycle: '_Cycle') -> Optional[Dict[str, torch.Tensor]]:
        """The previous plan shifted by the frames the history advanced, moved to
        start where the robot is; None without one."""
        if not (self._warm.available and self._warm_stamp is not None):
            return None
        dtype, horizon = self.online.predictor.dtype, self.horizon
        self._warm.shift = max(0, int(round((cycle.newest - self._warm_stamp)
                                            / self.online.frame_ns)))
        q = torch.as_tensor(cycle.state.q, dtype=dtype)
        init = self._warm.initial(horizon, q)
        if init is None or init['x'].shape[0] != horizon:
            return None
        # Plan from where the robot is: move the shifted plan by the tracking error.
        fade = torch.linspace(1.0, 0.0, horizon, dtype=dtype)[:, None]
        init['x'] = init['x'] + fade * (q - init['x'][0])
        return init

    def _problem(self, cycle: '_Cycle', config: OptimizationConfig,
                 robot: bool = True) -> MotionProblem:
        return MotionProblem(config, cycle.task, cycle.robot_task if robot else None,
                             scene=self.online.scene, dtype=self.online.predictor.dtype)

    def _plan_person_first(self, cycle: '_Cycle', config: OptimizationConfig,
                           init: Optional[Dict[str, torch.Tensor]],
                           on_human: Optional[Callable[[Prediction], None]]):
        """The person's own solve (c_H: their goal and obstacles; the network's
        prediction when there is neither), then the robot's (c_R + c_j) against
        it. With a share of 0 this is where the block rounds of a joint solve
        converge to, reached in one round; and the person's prediction can be
        handed out before the robot's solve."""
        start = time.perf_counter()
        states, points = cycle.network, cycle.network_points
        human_result = None
        task = cycle.task
        if task.goal is not None or self.online.scene is not None:
            share = None if config.solver.wall_time is None else \
                PERSON_BUDGET_SHARE * config.solver.wall_time
            human_problem = self._problem(cycle, config.with_solver(wall_time=share), robot=False)
            rows = None if init is None else self._warm.initial_goal_rows(
                self.horizon, max_age=config.solver.carried_cycles)
            human_result = human_problem.solve(
                None if init is None else {'delta': init['delta']}, goal_rows=rows)
            kept = human_result.no_progress and init is not None and 'states' in human_result.aux
            if not human_result.failed or kept:
                states = human_result.aux['states'].detach()
                points = human_result.aux.get('key_points')
        human_time = time.perf_counter() - start
        human = self._person_prediction(cycle, states, points, human_result, human_time,
                                        init is not None)
        if on_human is not None:
            on_human(human)
        delta = torch.zeros_like(cycle.network) if states is cycle.network else \
            human_result.variables['delta']
        # The robot's solve is the plan's last work: it gets all that is left.
        remaining = None if config.solver.wall_time is None else max(
            config.solver.wall_time - (time.perf_counter() - start), 0.0)
        robot_problem = self._problem(cycle, config.with_solver(wall_time=remaining)).block(
            human_states=states, human_key_points=points)
        result = robot_problem.solve(None if init is None else {'x': init['x']})
        result.variables = {'delta': delta.detach(), 'x': result.variables['x']}
        # The person's goal rows, for the next plan's warm start: (rows, linearised).
        rows = (human_result.goal_rows, human_result.linearisations > 0) \
            if human_result is not None and not human_result.failed else None
        return human, result, time.perf_counter() - start, rows, remaining

    def _plan_jointly(self, cycle: '_Cycle', config: OptimizationConfig,
                      init: Optional[Dict[str, torch.Tensor]]):
        """Person and robot in one solve (block rounds), for a person who yields
        a share of c_j to the robot."""
        start = time.perf_counter()
        result = self._problem(cycle, config).solve(init)
        solve_time = time.perf_counter() - start
        if result.failed:
            states, points = cycle.network, cycle.network_points
        else:
            states = result.aux['states'].detach()
            points = result.aux.get('key_points')
        human = self._person_prediction(cycle, states, points, result, solve_time,
                                        init is not None, stopped=result.failed)
        return human, result, solve_time

    def _person_prediction(self, cycle: '_Cycle', states: torch.Tensor,
                           points: Optional[torch.Tensor], result, solve_time: float,
                           warm_started: bool, stopped: bool = False) -> Prediction:
        """The person's prediction over the plan horizon, as the predictor publishes it."""
        online = self.online
        states = states.detach().to(torch.float64)
        if points is None:
            with torch.no_grad():
                points = online.human.torch_key_points(states, 'expmap')
        points = points.detach().to(torch.float64).numpy()
        optimised = result is not None and not result.failed and not stopped
        if result is None:      # nothing to bend the person's prediction towards
            reason = 'optimisation off' if not online.optimise else 'no goal and no obstacles'
        elif stopped:
            reason = (f'solver fell back: {result.reason}' if result.fell_back
                      else f'no progress within the budget: {result.reason}')
        elif result.failed:
            reason = (f'person solve fell back: {result.reason}' if result.fell_back
                      else f'person solve: no progress within the budget: {result.reason}')
        else:
            reason = 'joint plan'
        goal_error = end_of_horizon_goal_error(points, cycle.task.goal_index, cycle.task.goal)
        stamps = cycle.newest + np.round(np.arange(1, self.horizon + 1)
                                         * online.frame_ns).astype(np.int64)
        return Prediction(
            self.person, stamps, state_layout.expmap_to_urdf(states.numpy()), points,
            optimised=optimised, fell_back=(result is not None and result.failed) or stopped,
            solve_time=solve_time, predict_time=cycle.predict_time,
            last_stamp_ns=cycle.newest, rate=online.rate,
            age=(cycle.now_ns - cycle.newest) / NS_PER_S, warm_started=warm_started,
            solver=None if result is None else result.summary(), reason=reason,
            network_states_urdf=state_layout.expmap_to_urdf(
                cycle.network.double().numpy()), goal_error=goal_error)

    def _finish(self, cycle: '_Cycle', result, human: Prediction, solve_time: float,
                warm_started: bool,
                person_rows: Optional[Tuple[Optional[torch.Tensor], bool]] = None) -> RobotPlan:
        """The robot plan of a solve: its trajectory, or a stopping plan when the
        solve failed (the plan is then unchecked, so the robot stops where it is).
        ``person_rows``: (goal rows, linearised) of the person's solve, kept with
        the warm start."""
        horizon, state, goal = self.horizon, cycle.state, cycle.goal
        stamps = cycle.newest + np.round(np.arange(horizon + 1)
                                         * self.online.frame_ns).astype(np.int64)
        stopped = bool(result.failed)
        if stopped:
            if result.fell_back:
                self._warm.reset()
                self._warm_stamp = None
            self.stops += 1
            q = np.repeat(state.q[None], horizon + 1, axis=0)
        else:
            rows, linearised = person_rows if person_rows is not None else (None, True)
            self._warm.update(result.variables, rows, linearised)
            self._warm_stamp = cycle.newest
            x = result.variables['x'].detach().double().numpy()
            q = np.concatenate((state.q[None], x), axis=0)
        self.plans += 1
        points = human.key_points
        positions = self.robot.positions(q)[:, self.robot.frames.index(self.frame)]
        yaws = q[:, 2] if self.planar else np.zeros(len(q))
        diff = points[:, :, :2] - positions[1:, None, :2]
        min_distance = float(np.linalg.norm(diff, axis=-1).min()) - self.radius
        goal_error = float(np.linalg.norm(positions[-1, :goal.size] - goal))
        return RobotPlan(stamps, q, positions, yaws, human, min_distance,
                         min_distance >= self.config.safety_distance, stopped, goal_error,
                         solve_time, cycle.predict_time, warm_started, result.summary(),
                         (result.reason if result.fell_back
                          else f'no progress within the budget: {result.reason}') if stopped else '')


@dataclass
class _Cycle:
    """What one plan() call works from."""

    now_ns: int
    newest: int                      # the newest history stamp
    state: RobotState
    goal: np.ndarray
    task: HumanTask
    robot_task: RobotTask
    network: torch.Tensor            # (T, 66) the network's own prediction
    network_points: torch.Tensor     # (T, 9, 3) its key points
    predict_time: float
    late: List[Prediction] = field(default_factory=list)   # of the late frames, oldest first
    # Late stamps answered from the person's prediction (late_answer_mode 'continued').
    continued: List[int] = field(default_factory=list)
