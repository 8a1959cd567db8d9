"""One optimisation problem: the paper's total cost c(delta, x) = c_H + c_R + c_J.

A :class:`MotionProblem` assembles the cost terms of :mod:`.costs` for a
human task (a differentiable ``rollout(delta) -> states`` and the key-point
kinematics), an optional robot task and an optional scene, with the lambda
weights of an :class:`~.config.OptimizationConfig`. Terms whose weight is 0
or whose inputs are absent are not computed. The variables are ``delta``
(T, 66) and/or ``x`` (T, nq); the rollout runs once per evaluation, and not
at all when only the robot is optimised (the human prediction is then fixed).
"""

from __future__ import annotations

from typing import Callable, Dict, Optional, Sequence

import numpy as np
import torch

from hmp_ros.robot.model import RobotModel
from hmp_ros.scene.primitives import Scene
from hmp_ros.skeleton import KEY_POINT_INDEX, KEY_POINTS, STATE_DIM

from . import costs
from .config import OptimizationConfig
from .solver import Evaluation, SolveResult, Variables, solve

Rollout = Callable[[torch.Tensor], torch.Tensor]
KeyPointsFn = Callable[[torch.Tensor], torch.Tensor]


def _tensor(value, dtype, what: str, size: Optional[int] = None) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(value, dtype=np.float64) if not torch.is_tensor(value) else value)
    t = t.detach().to(dtype)
    if size is not None and t.numel() != size:
        raise ValueError(f'{what} must have {size} values, got {t.numel()}')
    if not torch.isfinite(t).all():
        raise ValueError(f'{what} must be finite')
    return t


def observed_base_travel(history) -> np.ndarray:
    """Metres the base moved in x-y from the first to the last frame of
    ``history`` (..., H, 66): about 0 for a person standing, about 1 for one
    walking a second."""
    history = np.asarray(history, dtype=np.float64)
    return np.linalg.norm(history[..., -1, :2] - history[..., 0, :2], axis=-1)


def goal_reach(goal, start_points) -> Optional[float]:
    """Metres in x-y from the base origin now (``start_points`` (9, 3), the
    pelvis key point) to ``goal``, or None without either."""
    if goal is None or start_points is None:
        return None
    goal = np.asarray(torch.as_tensor(goal).detach().cpu(), dtype=np.float64).reshape(-1)
    base = np.asarray(torch.as_tensor(start_points).detach().cpu(),
                      dtype=np.float64).reshape(-1, 3)[KEY_POINT_INDEX['pelvis']]
    return float(np.linalg.norm(goal[:2] - base[:2]))


class HumanTask:
    """The human side: rollout, kinematics, horizon, and optionally a goal.

    ``goal`` (3 values, or 2 for x-y) is for key point ``goal_index`` at the
    last step; ``start_points`` (9, 3) are the key points now (they anchor
    the arc lengths); ``obstacle_points`` picks the key points kept off
    obstacles (default: all 9). ``batched``: ``rollout`` also takes a batch
    (B, T, 66) of delta and returns (B, T, 66) states (e.g. a
    :class:`~hmp_ros.model.predictor.PreparedRollout`); the Gauss-Newton
    solver then gets its Jacobian rows from one batched pass.
    ``reference_states`` (T, 66), if known, are ``rollout(0)`` (the network's
    own prediction): it saves the problem that rollout, and
    ``reference_key_points`` (T, 9, 3), if known, their key points.
    ``base_travel``: metres the person's base moved in x-y over the observed
    history (:func:`observed_base_travel`), which decides whether a hand goal
    is reached with the limb (a person standing) or the whole body
    (:meth:`OptimizationConfig.off_limb_factor`); None: unknown, the paper's
    plain ``||delta||^2``.
    ``companion_deltas`` (C', T, 66): rows for the companion histories of a
    rollout that has them (:meth:`PreparedRollout.rollout_with_companions`);
    the Gauss-Newton solver's first pass carries them and leaves their states in
    ``companion_states`` (None until then, or if the solve never made that pass).
    """

    def __init__(self, rollout: Rollout, key_points_fn: KeyPointsFn, horizon: int,
                 goal=None, goal_index: int = KEY_POINT_INDEX['rWrist'], start_points=None,
                 obstacle_points: Optional[Sequence[int]] = None, batched: bool = False,
                 reference_states: Optional[torch.Tensor] = None,
                 reference_key_points: Optional[torch.Tensor] = None,
                 base_travel: Optional[float] = None):
        if not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f'horizon must be a positive integer, got {horizon!r}')
        if not 0 <= int(goal_index) < len(KEY_POINTS):
            raise ValueError(f'goal_index must be in 0..{len(KEY_POINTS) - 1}, got {goal_index}')
        self.rollout = rollout
        self.network_rollout = rollout     # as given; ``rollout`` may blend it (use_state_mask)
        self.key_points_fn = key_points_fn
        self.horizon = int(horizon)
        self.goal = goal
        self.goal_index = int(goal_index)
        self.start_points = start_points
        self.base_travel = None if base_travel is None else float(base_travel)
        self.obstacle_points = list(range(len(KEY_POINTS))) if obstacle_points is None \
            else [int(i) for i in obstacle_points]
        self.batched = bool(batched)
        self.reference_states = None if reference_states is None else \
            torch.as_tensor(reference_states).detach()
        self.reference_key_points = None if reference_key_points is None \
            or reference_states is None else torch.as_tensor(reference_key_points).detach()
        # Seconds one rollout takes, if the caller measured it: budgeted solves
        # skip a block they cannot finish.
        self.rollout_seconds: Optional[float] = None
        self.companion_deltas: Optional[torch.Tensor] = None
        self.companion_states: Optional[torch.Tensor] = None

    def use_state_mask(self, mask: Optional[torch.Tensor],
                       hold: Optional[torch.Tensor] = None) -> None:
        """From now on ``rollout`` takes the share ``1 - mask`` (66,) of each state
        channel from the network's own prediction, with the share ``hold`` of it
        held at its first frame (:class:`.off_limb.OffLimbFromNetwork`); None: the
        given rollout's states throughout. :class:`MotionProblem` sets both from
        its config's gates (``off_limb_states``, ``standing_lower_body``)."""
        if mask is None:
            self.rollout = self.network_rollout
            return
        from .off_limb import OffLimbFromNetwork
        self.rollout = OffLimbFromNetwork(self.network_rollout, mask, self, self.batched, hold)

    @property
    def state_mask(self) -> Optional[torch.Tensor]:
        """(66,) the mask :meth:`use_state_mask` set, or None (no blending)."""
        from .off_limb import OffLimbFromNetwork
        return self.rollout.mask if isinstance(self.rollout, OffLimbFromNetwork) else None

    @property
    def state_hold(self) -> Optional[torch.Tensor]:
        """(66,) the hold :meth:`use_state_mask` set, or None."""
        from .off_limb import OffLimbFromNetwork
        return self.rollout.hold if isinstance(self.rollout, OffLimbFromNetwork) else None

    def batch_rollout(self, delta: torch.Tensor) -> torch.Tensor:
        """(B, T, 66) delta -> (B, T, 66) states: one batched call, or row by row."""
        if self.batched:
            return self.rollout(delta)
        return torch.stack([self.rollout(row) for row in delta.unbind(0)])


class RobotTask:
    """The robot side: model, current configuration, goal of one frame.

    ``frame`` (default the model's first tracked frame) is the point whose
    position gets the goal, obstacle and human-robot terms; it stands for the
    centre of its link's collision body (radius from the URDF). ``goal`` is a
    position of that frame (3 values, or 2 for x-y).
    """

    def __init__(self, robot: RobotModel, start, goal=None, frame: Optional[str] = None,
                 step_time: float = 1.0 / 30.0):
        self.robot = robot
        self.start = np.asarray(start, dtype=np.float64).reshape(-1)
        if self.start.size != robot.nq:
            raise ValueError(f'robot start must have nq={robot.nq} values, got {self.start.size}')
        self.frame = frame or robot.frames[0]
        if self.frame not in robot.frames:
            raise ValueError(f'frame {self.frame!r} is not tracked by the robot model '
                             f'(tracked: {list(robot.frames)})')
        self.frame_index = robot.frames.index(self.frame)
        self.goal = None if goal is None else np.asarray(goal, dtype=np.float64).reshape(-1)
        if self.goal is not None and self.goal.size not in (2, 3):
            raise ValueError(f'robot goal must have 2 or 3 values, got {self.goal.size}')
        self.radius = robot.frame_radius(self.frame)
        if not (np.isfinite(step_time) and step_time > 0):
            raise ValueError(f'step_time must be a positive number of seconds, got {step_time!r}')
        # Largest change of each coordinate per step (URDF velocity limits; none: unlimited).
        limits = robot.velocity_limits
        self.step_limit = np.where(np.isfinite(limits) & (limits > 0), limits * step_time, np.inf)
        self._goal_q: Optional[np.ndarray] = None

    def goal_configuration(self) -> np.ndarray:
        """A configuration reaching the goal (IK from the start); the start without a goal."""
        if self.goal is None:
            return self.start.copy()
        if self._goal_q is None:
            self._goal_q = self.robot.inverse_kinematics(self.frame, self.goal, self.start)
        return self._goal_q

    def straight_line(self, horizon: int) -> np.ndarray:
        """(T, nq): from the start (excluded) to the goal configuration at the last step."""
        s = np.arange(1, horizon + 1, dtype=np.float64)[:, None] / horizon
        return self.start[None] + s * (self.goal_configuration() - self.start)[None]

    def start_position(self) -> np.ndarray:
        return self.robot.positions(self.start)[self.frame_index]


class MotionProblem:
    """c(delta, x) of the seed for the given tasks; see the module docstring."""

    def __init__(self, config: OptimizationConfig, human: Optional[HumanTask] = None,
                 robot: Optional[RobotTask] = None, scene: Optional[Scene] = None,
                 optimize_human: bool = True, optimize_robot: bool = True,
                 dtype: Optional[torch.dtype] = None):
        if human is None and robot is None:
            raise ValueError('a problem needs a human task, a robot task or both')
        self.config = config
        self.human = human
        self.robot = robot
        self.scene = scene if scene is not None and len(scene) else None
        self.dtype = dtype or torch.get_default_dtype()
        self.optimize_human = optimize_human and human is not None
        self.optimize_robot = optimize_robot and robot is not None
        if not (self.optimize_human or self.optimize_robot):
            raise ValueError('nothing to optimise')
        self.horizon = human.horizon if human is not None else None
        w = config.weights
        self._w = w
        self._control_weights = None
        # Fixed inputs, converted once.
        if human is not None:
            self._human_goal = None if human.goal is None else _tensor(
                human.goal, self.dtype, 'human goal')
            if self._human_goal is not None and self._human_goal.numel() not in (2, 3):
                raise ValueError('human goal must have 2 or 3 values')
            self._start_points = None if human.start_points is None else _tensor(
                human.start_points, self.dtype, 'start key points').reshape(-1, 3)
            reach = goal_reach(self._human_goal, self._start_points)
            self._control_weights = config.control_channel_weights(
                human.goal_index, human.base_travel, reach)
            # The states off a hand goal's limb: the network's own for a person
            # standing with the goal in reach (off_limb_states), before any rollout.
            if self._human_goal is None:
                human.use_state_mask(None)
            else:
                human.use_state_mask(
                    config.off_limb_state_mask(human.goal_index, human.base_travel, reach),
                    config.lower_body_hold(human.goal_index, human.base_travel, reach))
        if robot is not None:
            if self.horizon is None:
                raise ValueError('a robot-only problem is not supported: give the human task '
                                 '(its horizon sets the robot trajectory length)')
            self._robot_start = _tensor(robot.start, self.dtype, 'robot start')
            self._robot_start_point = _tensor(robot.start_position(), self.dtype, 'robot start point')
            self._robot_goal = None if robot.goal is None else _tensor(robot.goal, self.dtype, 'robot goal')
            self._K = costs.smoothness_matrix(self.horizon, config.smoothness, self.dtype)
            finite = np.isfinite(robot.step_limit)
            self._step_limit = torch.as_tensor(np.where(finite, robot.step_limit, 1e9), dtype=self.dtype) \
                if finite.any() else None
        self._fixed_human: Optional[Dict[str, torch.Tensor]] = None
        self._rigid_offsets: Optional[torch.Tensor] = None
        self._fixed_robot: Optional[torch.Tensor] = None

    # --------------------------------------------------------------- variables
    def zero_delta(self) -> torch.Tensor:
        return torch.zeros(self.horizon, STATE_DIM, dtype=self.dtype)

    def straight_line(self) -> torch.Tensor:
        return torch.as_tensor(self.robot.straight_line(self.horizon), dtype=self.dtype)

    def initial(self) -> Variables:
        """The unoptimised variables: delta = 0, the robot's straight line."""
        out = {}
        if self.optimize_human:
            out['delta'] = self.zero_delta()
        if self.optimize_robot:
            out['x'] = self.straight_line()
        return out

    # -------------------------------------------------------------- evaluation
    def _human(self, delta: Optional[torch.Tensor], states: Optional[torch.Tensor] = None,
               key_points: Optional[torch.Tensor] = None) -> Dict[str, torch.Tensor]:
        if states is not None:
            states = states.to(self.dtype)
            if key_points is None:
                key_points = self.human.key_points_fn(states)
            return {'states': states, 'key_points': key_points.to(self.dtype)}
        if delta is None:
            if self._fixed_human is None:
                with torch.no_grad():
                    # clone(): the rollout may return inference-mode tensors
                    known = self.human.reference_states
                    states = self.human.rollout(self.zero_delta()).clone() if known is None \
                        else known.to(self.dtype).clone()
                    points = self.human.reference_key_points
                    points = self.human.key_points_fn(states).clone() if points is None \
                        or known is None else points.to(self.dtype).clone()
                self._fixed_human = {'states': states, 'key_points': points}
            return self._fixed_human
        states = self.human.rollout(delta)
        if states.shape != (self.horizon, STATE_DIM):
            raise ValueError(f'rollout must return ({self.horizon}, {STATE_DIM}) states, '
                             f'got {tuple(states.shape)}')
        states = states.to(self.dtype)
        return {'states': states, 'key_points': self.human.key_points_fn(states).to(self.dtype)}

    def human_robot_margin(self) -> float:
        """Centre distance below which the 'margin' form acts (robot radius + safety + buffer)."""
        return self.robot.radius + self.config.safety_distance + self.config.human_robot.buffer

    def _human_points_for_joint(self, human: Dict[str, torch.Tensor]) -> torch.Tensor:
        """The human key points as c_j sees them (``human_robot.human_points``).

        'full': the key points themselves. 'rigid': the body of the reference
        prediction (delta = 0, computed once per problem) carried along by the
        base translation of the current one, ``base_t + (p0_t - base0_t)``: a
        function of delta through the base translation only. c_j then moves
        the human as a rigid body, whose response to delta the Gauss-Newton
        model captures (every delta_k's base part shifts the key points at
        steps t >= k), while a full-body c_j would also push through every
        joint angle, where the model has only lambda_1 of curvature.
        """
        if self.config.human_robot.human_points == 'full':
            return human['key_points']
        return human['states'][:, None, :3] + self._rigid()

    def _rigid(self) -> torch.Tensor:
        """(T, 9, 3) key points relative to the base in the reference prediction."""
        if self._rigid_offsets is None:
            reference = self._human(None)
            self._rigid_offsets = (reference['key_points']
                                   - reference['states'][:, None, :3]).detach()
        return self._rigid_offsets

    def block(self, human_states: Optional[torch.Tensor] = None,
              robot_x: Optional[torch.Tensor] = None,
              human_robot_share: float = 1.0,
              human_key_points: Optional[torch.Tensor] = None) -> 'MotionProblem':
        """This problem with the human held at ``human_states`` (T, 66) (their key
        points ``human_key_points``, if known) and/or the robot at ``robot_x``
        (T, nq): the blocks of a block-coordinate solve.
        The costs are this problem's (c_j keeps its reference body), c_j
        weighted by ``human_robot_share`` (the person's share of it)."""
        import copy
        if self.human is not None and self.config.human_robot.human_points == 'rigid':
            self._rigid()
        out = copy.copy(self)
        if human_states is not None:
            states = human_states.detach().to(self.dtype)
            if human_key_points is not None:
                points = human_key_points.detach().to(self.dtype)
            else:
                with torch.no_grad():
                    points = self.human.key_points_fn(states).to(self.dtype)
            out.optimize_human = False
            out._fixed_human = {'states': states, 'key_points': points}
        if robot_x is not None:
            out.optimize_robot = False
            out._fixed_robot = robot_x.detach().to(self.dtype)
        if human_robot_share != 1.0:
            out.config = self.config.with_weights(
                human_robot=self.config.weights.human_robot * human_robot_share)
            out._w = out.config.weights
        return out

    def evaluate(self, variables: Variables, human_states: Optional[torch.Tensor] = None,
                 human_key_points: Optional[torch.Tensor] = None) -> Evaluation:
        """Total cost and its (unweighted) terms at ``variables``.

        ``human_states`` (T, 66), if given, are the rollout of ``variables['delta']``
        computed by the caller (the Gauss-Newton solver batches it), and
        ``human_key_points`` (T, 9, 3), if given, their key points.
        """
        w, cfg = self._w, self.config
        terms: Dict[str, torch.Tensor] = {}
        aux: Dict[str, torch.Tensor] = {}
        delta = variables.get('delta')
        points = None
        if self.human is not None:
            human = self._human(delta, human_states, human_key_points)
            points = human['key_points']
            aux.update(human)
            if delta is not None and w.control > 0:
                terms['control'] = costs.control_cost(delta, self._control_weights)
            if self._human_goal is not None and w.goal > 0:
                terms['goal'] = costs.goal_cost(points[-1, self.human.goal_index], self._human_goal)
            if self.scene is not None and w.obstacle > 0:
                idx = self.human.obstacle_points
                start = None if self._start_points is None else self._start_points[idx]
                terms['obstacle'] = costs.obstacle_cost(points[:, idx], self.scene.sdf, cfg.alpha, start)
        if self.robot is not None:
            x = variables.get('x')
            if x is None:
                if self._fixed_robot is None:
                    self._fixed_robot = self.straight_line()
                x = self._fixed_robot
            robot_points = self.robot.robot.frame_positions(x)[:, self.robot.frame_index]  # (T, 3)
            aux['x'] = x
            aux['robot_points'] = robot_points
            if self._robot_goal is not None and w.robot_goal > 0:
                terms['robot_goal'] = costs.goal_cost(robot_points[-1], self._robot_goal)
            if self.scene is not None and w.robot_obstacle > 0:
                terms['robot_obstacle'] = costs.obstacle_cost(
                    robot_points, self.scene.sdf, cfg.alpha, self._robot_start_point, self.robot.radius)
            if 'x' in variables and w.robot_smoothness > 0:
                terms['robot_smoothness'] = costs.smoothness_cost(x, self._robot_start, matrix=self._K)
            if 'x' in variables and w.robot_velocity > 0:
                terms['robot_velocity'] = costs.velocity_cost(x, self._robot_start)
            if 'x' in variables and w.robot_speed > 0 and self._step_limit is not None:
                terms['robot_speed'] = costs.speed_limit_cost(x, self._robot_start, self._step_limit)
            if points is not None and w.human_robot > 0:
                hr = cfg.human_robot
                joint_points = self._human_points_for_joint(human)
                aux['joint_points'] = joint_points
                terms['human_robot'] = costs.human_robot_cost(
                    joint_points, robot_points, alpha=hr.alpha, human_start=self._start_points,
                    robot_start=self._robot_start_point, planar=hr.planar, form=hr.form,
                    margin=self.human_robot_margin() if hr.form == 'margin' else None)
        weight = {'control': w.control, 'goal': w.goal, 'obstacle': w.obstacle,
                  'robot_goal': w.robot_goal, 'robot_obstacle': w.robot_obstacle,
                  'robot_smoothness': w.robot_smoothness, 'human_robot': w.human_robot,
                  'robot_velocity': w.robot_velocity, 'robot_speed': w.robot_speed}
        if terms:
            total = sum(weight[k] * v for k, v in terms.items())
        else:
            total = sum((v.sum() * 0 for v in variables.values()), torch.zeros((), dtype=self.dtype))
        return Evaluation(total, terms, aux)

    __call__ = evaluate

    def _complete(self, given: Optional[Variables], what: str) -> Variables:
        """``given`` checked against the problem's variables; missing ones unoptimised."""
        base = self.initial()
        if given is None:
            return base
        out = {}
        for k, v in base.items():
            if k in given:
                g = torch.as_tensor(given[k])
                if tuple(g.shape) != tuple(v.shape):
                    raise ValueError(f'{what} {k} has shape {tuple(g.shape)}, '
                                     f'the problem needs {tuple(v.shape)}')
                v = g.detach().to(self.dtype)
            out[k] = v
        return out

    @property
    def control_weights(self) -> Optional[torch.Tensor]:
        """(66,) relative weights of c_c per channel of delta (None: all 1)."""
        return self._control_weights

    def solve(self, init: Optional[Variables] = None,
              fallback: Optional[Variables] = None,
              goal_rows: Optional[torch.Tensor] = None,
              goal_point: Optional[torch.Tensor] = None) -> SolveResult:
        """Optimise from ``init`` (e.g. a warm start; default the unoptimised
        variables). If the guard trips, ``fallback`` is returned: by default the
        unoptimised variables (delta = 0, the robot's straight line); pass e.g.
        the previous robot plan to keep it instead. ``goal_rows``: a previous
        solve's ``SolveResult.goal_rows``, ``goal_point``: where ``init``'s goal
        key point is expected (Gauss-Newton; see :func:`solve_gauss_newton`)."""
        init, fallback = self._complete(init, 'initial'), self._complete(fallback, 'fallback')
        if self.config.solver.method == 'gauss_newton':
            from .gauss_newton import solve_gauss_newton
            return solve_gauss_newton(self, init, fallback, self.config.solver, goal_rows,
                                      goal_point)
        return solve(self.evaluate, init, fallback, self.config.solver)
