"""Optimisation settings: the lambda weights, alpha, solver budgets, safety distance.

Read from ``config/optimization.yaml`` (documented there). Every key has a
default here; unknown keys and bad values are errors that name the key.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Union


from hmp_ros.safe_io import YamlFileError, load_yaml, one_line
from hmp_ros.skeleton import JOINT_NAMES, KEY_POINT_INDEX, KEY_POINTS, limb_of, rotation_slice

from .costs import HUMAN_ROBOT_FORMS, SMOOTHNESS_VARIANTS


class ConfigError(ValueError):
    """An optimisation configuration that cannot be used."""


@dataclass(frozen=True)
class Weights:
    """The paper's lambda_1..lambda_7."""

    control: float = 1000.0         # lambda_1  c_c = ||delta||^2
    goal: float = 1000.0            # lambda_2  c_g
    obstacle: float = 1.0           # lambda_3  c_o
    robot_goal: float = 1000.0      # lambda_4  c_Rg
    robot_obstacle: float = 1.0     # lambda_5  c_Ro
    robot_smoothness: float = 1000.0  # lambda_6  c_smooth
    human_robot: float = 1.0e5      # lambda_7  c_j
    robot_velocity: float = 1.0     # c_v = sum_t |x_t - x_{t-1}|^2 (not in the paper; see optimization.yaml)
    robot_speed: float = 1.0e7      # c_s: squared hinge on steps beyond the URDF velocity limits


@dataclass(frozen=True)
class HumanRobotConfig:
    form: str = 'margin'   # 'paper' or 'margin' (see costs.human_robot_cost)
    alpha: float = 5.0     # 1/m, for form 'paper'
    planar: bool = True    # distances in x-y only (a mobile base and a walking human)
    buffer: float = 0.15   # m: the margin form acts below safety_distance + buffer
    human_points: str = 'rigid'   # 'rigid' or 'full' (see MotionProblem._human_points_for_joint)
    human_share: float = 0.0      # the person's share of c_j in the joint solve (0: the robot yields)


SOLVER_METHODS = ('gauss_newton', 'lbfgs')
HUMAN_POINTS = ('rigid', 'full')
DELTA_CHANNELS = ('all', 'base_xy')
COLD_START_MODES = ('auto', 'solve', 'defer')
CARRIED_FIRST_TRIALS = ('within_budget', 'always')
TRIAL_STEP_COUNTS = (1, 3, 5)
WARM_START_ALIGNMENTS = ('lag', 'time')     # WarmStart.initial / initial_goal_rows
# How δ passes a network's velocity skip (hmp_ros.model.network).
DELTA_MODES = ('acceleration', 'velocity')
# Where the states off a hand goal's limb come from for a person standing
# (OptimizationConfig.off_limb_state_mask): the network's own prediction, or
# the rollout with delta everywhere (the paper).
OFF_LIMB_STATES = ('network', 'optimised')
STANDING_LOWER_BODY = ('network', 'held')
# The channels 'held' keeps still: the base (translation and rotation) and the legs.
LOWER_BODY_JOINTS = ('lHip', 'lKnee', 'lAnkle', 'lToe', 'rHip', 'rKnee', 'rAnkle', 'rToe')


@dataclass(frozen=True)
class SolverConfig:
    method: str = 'gauss_newton'            # or 'lbfgs' (the reference)
    max_iterations: int = 100
    max_evaluations: Optional[int] = None   # default 2.5 x max_iterations
    wall_time: Optional[float] = None       # seconds; None = no limit
    history_size: int = 20
    line_search: Optional[str] = 'strong_wolfe'   # or None (fixed step lr)
    lr: float = 1.0
    tolerance_grad: float = 1e-7
    tolerance_change: float = 1e-9
    # Gauss-Newton / Levenberg-Marquardt (hmp_ros.optim.gauss_newton)
    damping: float = 1e-3                   # initial LM damping (added to the Hessian's diagonal)
    tolerance_cost: float = 1e-4            # stop when a step lowers the cost by less than this share
    delta_knots: int = 0                    # 0: delta per step; K >= 2: K knots, linearly interpolated
    delta_channels: str = 'all'             # 'all' or 'base_xy' (x, y of the base only)
    joint_rounds: int = 3                   # robot/human block rounds of a joint solve
    max_robot_step: Optional[float] = 0.2   # m (rad) a robot coordinate may move per step; None: no limit
    secant_steps: int = 2                   # goal-only problems: steps per linearisation on a
                                            # Broyden-updated goal Jacobian (one rollout each)
    carried_cycles: int = 10                # goal-only problems, online: consecutive cycles that start
                                            # from the previous cycle's goal rows (no backward pass)
                                            # before one linearises again; 0 = off
    warm_start_alignment: str = 'lag'       # online: how the previous cycle's delta and goal rows
                                            # seed the next: 'lag' (step t from the old step with
                                            # as many steps to the horizon's end) or 'time'
                                            # (shifted by the frames since); see WarmStart
    speculative_step: bool = False          # goal-only problems, online: the carried step's trials
                                            # from the expected goal point, in the start point's
                                            # rollout (one pass less; less converged)
    carried_probes: int = 3                 # goal-only problems, online: time profiles of the probes
                                            # that correct carried rows in the start point's
                                            # rollout (3 x profiles + 1 batch rows); 0 = off
    carried_probes_min_budget: float = 0.04  # s: probes only with no wall_time or one this long
    exact_min_budget: Optional[float] = 0.045  # s: goal-only solves with a wall_time this long
                                            # linearise exactly every cycle instead of carrying
                                            # rows (carries_goal_rows); None = always carry
    cold_start: str = 'solve'               # goal-only problems, online: a first cycle (no warm
                                            # start, no rows) 'solve's as any other, or 'defer's its
                                            # linearisation to after publication; 'auto': defers
                                            # when it would overrun wall_time (OnlinePredictor)
    carried_first_trial: str = 'always'     # goal-only problems, online: the trial after a
                                            # carried start point is taken whatever the clock says;
                                            # 'within_budget': skipped when the pass just measured
                                            # says it would overrun wall_time (the cycle keeps the
                                            # start point and its rows)
    trial_steps: int = 5                    # Gauss-Newton, batched rollouts: candidates per
                                            # trial batch; 5 = the step, its half and quarter, and
                                            # the step damped 1e3 and 1e6 times more; 3 = the step,
                                            # its half, damped 1e3 times more; 1 = the step alone
    carried_trial_steps: int = 3            # the same for the trials of a model of carried goal
                                            # rows (its step and secant steps): 5, 3 or 1
    robot_block: bool = True                # Gauss-Newton: the robot alone (the person held) in
                                            # numpy (hmp_ros.optim.robot_block); false: through
                                            # MotionProblem.evaluate and autograd (the reference)

    def carries_goal_rows(self) -> bool:
        """Whether an online goal-only solve starts from carried goal rows.

        Carried rows save the backward pass where the budget cannot hold one;
        where it holds an exact linearisation and its trial (``wall_time`` at
        least ``exact_min_budget``), the exact step converges further in the
        same cycle time (README, "Real time")."""
        if self.carried_cycles <= 0:
            return False
        return self.exact_min_budget is None or self.wall_time is None \
            or self.wall_time < self.exact_min_budget


@dataclass(frozen=True)
class OptimizationConfig:
    weights: Weights = field(default_factory=Weights)
    alpha: float = 20.0                 # 1/m, obstacle potential exp(-alpha SDF)
    smoothness: str = 'free_end'        # robot K: 'paper' or 'free_end'
    safety_distance: float = 0.2        # m, human key point to robot body surface
    human_robot: HumanRobotConfig = field(default_factory=HumanRobotConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    warm_start_shift: int = 1           # steps the previous solution is shifted by
    delta_mode: str = 'acceleration'    # or 'velocity' (see DELTA_MODES)
    base_position_control: float = 1.0     # c_c's weight on delta's base-position channels
                                           # for goals off the base, relative to the others
                                           # (1: the paper's ||delta||^2)
    off_limb_control: float = 1.0          # c_c's weight on delta's channels off the goal
                                           # key point's limb (skeleton.limb_of), relative
                                           # to the limb's, for a person standing (1: the
                                           # paper's ||delta||^2)
    standing_travel: float = 0.1           # m: observed base travel (x-y, over the history)
                                           # up to which off_limb_control applies in full
    moving_travel: float = 0.3             # m: from which it does not apply (1); log-linear
                                           # in between
    within_reach: float = 0.5              # m: goal's x-y distance from the base now up to
                                           # which off_limb_control applies in full
    beyond_reach: float = 0.7              # m: from which it does not apply (1)
    off_limb_states: str = 'network'       # states off the limb under the same gates:
                                           # 'network' (its own prediction) or 'optimised'
                                           # (the paper: the rollout with delta); OFF_LIMB_STATES
    standing_lower_body: str = 'held'      # with off_limb_states 'network', under the same
                                           # gates: the base and legs from the network's
                                           # prediction ('network') or 'held' where its first
                                           # frame puts them (a hand goal in reach needs no
                                           # step); STANDING_LOWER_BODY

    def off_limb_share(self, base_travel: Optional[float],
                       goal_reach: Optional[float]) -> float:
        """How fully a hand goal is the limb's alone, in [0, 1]: 1 for a person
        standing (``base_travel`` metres of x-y travel over the observed history at
        most ``standing_travel``) with the goal ``goal_reach`` metres (x-y) from the
        base now at most ``within_reach``; 0 from ``moving_travel`` or
        ``beyond_reach`` on, or with either unknown (None); linear in between on
        each, multiplied."""
        if base_travel is None or goal_reach is None:
            return 0.0
        if not (math.isfinite(base_travel) and math.isfinite(goal_reach)):
            return 0.0

        def share(value: float, low: float, high: float) -> float:
            return min(1.0, max(0.0, (float(value) - low) / (high - low)))

        return (1.0 - share(base_travel, self.standing_travel, self.moving_travel)) \
            * (1.0 - share(goal_reach, self.within_reach, self.beyond_reach))

    def off_limb_factor(self, base_travel: Optional[float],
                        goal_reach: Optional[float]) -> float:
        """c_c's weight off the goal's limb for a person whose base travelled
        ``base_travel`` metres (x-y) over the observed history, with the goal
        ``goal_reach`` metres (x-y) from where the base is now: a person standing
        reaches a goal within arm's length with the limb; a walking one, or a
        goal beyond reach, is carried by the whole body. Either unknown (None):
        1, the paper's plain ||delta||^2."""
        if self.off_limb_control == 1.0:
            return 1.0
        return float(self.off_limb_control ** self.off_limb_share(base_travel, goal_reach))

    def off_limb_state_mask(self, goal_index: Optional[int] = None,
                            base_travel: Optional[float] = None,
                            goal_reach: Optional[float] = None) -> Optional['torch.Tensor']:
        """(66,) share of each state channel that comes from the rollout with delta;
        the rest comes from the network's own prediction (delta = 0):
        ``off_limb_states`` 'network' gives 1 on the goal key point's limb and
        1 - :meth:`off_limb_share` elsewhere (the base included). None where every
        share is 1: 'optimised', no goal, a goal on the pelvis, or a share of 0."""
        share = self._network_states_share(goal_index, base_travel, goal_reach)
        return None if share is None else _limb_of_goal(goal_index, off_limb=1.0 - share)

    def _network_states_share(self, goal_index: Optional[int], base_travel: Optional[float],
                              goal_reach: Optional[float]) -> Optional[float]:
        """:meth:`off_limb_share` where states off the limb come from the network
        (``off_limb_states`` 'network', a goal off the pelvis, a share above 0), else None."""
        if self.off_limb_states != 'network' or goal_index is None \
                or goal_index == KEY_POINT_INDEX['pelvis']:
            return None
        share = self.off_limb_share(base_travel, goal_reach)
        return share if share > 0.0 else None

    def lower_body_hold(self, goal_index: Optional[int] = None,
                        base_travel: Optional[float] = None,
                        goal_reach: Optional[float] = None) -> Optional['torch.Tensor']:
        """(66,) share of each state channel held at the network's first predicted
        frame instead of following its prediction (:func:`~.off_limb.blend_states`):
        :meth:`off_limb_share` on the base and the legs with ``standing_lower_body``
        'held', 0 elsewhere. None where nothing is held: 'network', states not
        from the network (:meth:`off_limb_state_mask` None), or a share of 0."""
        share = None if self.standing_lower_body != 'held' else \
            self._network_states_share(goal_index, base_travel, goal_reach)
        if share is None:
            return None
        return _joint_channels(LOWER_BODY_JOINTS, share, elsewhere=0.0, base=True)

    def control_channel_weights(self, goal_index: Optional[int] = None,
                                base_travel: Optional[float] = None,
                                goal_reach: Optional[float] = None
                                ) -> Optional['torch.Tensor']:
        """(66,) relative weights of c_c per channel of delta for a goal on key point
        ``goal_index`` (None: no goal), ``goal_reach`` metres from the base of a
        person whose base travelled ``base_travel`` metres over the history
        (:meth:`off_limb_factor`), or None when all are 1 (always for a goal on
        the pelvis, which the base has to carry there)."""
        off_limb = 1.0 if goal_index is None else self.off_limb_factor(base_travel, goal_reach)
        if goal_index == KEY_POINT_INDEX['pelvis'] \
                or (self.base_position_control == 1.0 and off_limb == 1.0):
            return None
        weights = _limb_of_goal(goal_index, off_limb=float(off_limb))
        weights[:3] *= self.base_position_control
        return weights

    @classmethod
    def from_dict(cls, data: Optional[Mapping[str, Any]], source: str = 'optimization config'
                  ) -> 'OptimizationConfig':
        # Only a missing document means the defaults; [] or 0 is a mistake.
        return _build(cls, {} if data is None else data, source)

    @classmethod
    def from_yaml(cls, path: Union[str, Path]) -> 'OptimizationConfig':
        path = Path(path)
        try:
            text = path.read_text(encoding='utf-8')
        except OSError as exc:
            raise ConfigError(f'cannot read {path}: {one_line(exc)}') from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f'{path}: not a YAML text file (byte {exc.start} is not '
                              'UTF-8)') from None
        try:
            data = load_yaml(text, str(path))   # yaml.safe_load; duplicate keys refused
        except YamlFileError as exc:
            raise ConfigError(str(exc)) from None
        return cls.from_dict(data, str(path))

    @classmethod
    def default(cls) -> 'OptimizationConfig':
        """The package's ``config/optimization.yaml`` (built-in defaults if absent)."""
        try:
            from hmp_ros.resources import config_path
            return cls.from_yaml(config_path('optimization.yaml'))
        except FileNotFoundError:
            return cls()

    def replace(self, **changes) -> 'OptimizationConfig':
        return dataclasses.replace(self, **changes)

    def with_weights(self, **weights: float) -> 'OptimizationConfig':
        return dataclasses.replace(self, weights=dataclasses.replace(self.weights, **weights))

    def with_solver(self, **solver) -> 'OptimizationConfig':
        return dataclasses.replace(self, solver=dataclasses.replace(self.solver, **solver))


def _limb_of_goal(goal_index: Optional[int], off_limb: float) -> 'torch.Tensor':
    """(66,) float64: 1 on the rotations of the goal key point's limb
    (:func:`~hmp_ros.skeleton.limb_of`), ``off_limb`` elsewhere (everywhere for
    no goal)."""
    joints = () if goal_index is None else limb_of(KEY_POINTS[goal_index])
    return _joint_channels(joints, 1.0, elsewhere=off_limb)


def _joint_channels(joints, value: float, elsewhere: float, base: bool = False) -> 'torch.Tensor':
    """(66,) float64: ``value`` on the rotations of ``joints`` (and on the base's
    six channels with ``base``), ``elsewhere`` on the rest."""
    import torch
    values = torch.full((66,), elsewhere, dtype=torch.float64)
    if base:
        values[:6] = value
    for joint in joints:
        values[rotation_slice(JOINT_NAMES.index(joint) + 1)] = value
    return values


def _build(cls, data: Mapping[str, Any], where: str):
    if not isinstance(data, Mapping):
        raise ConfigError(f'{where}: expected a mapping, got {type(data).__name__}')
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f'{where}: unknown keys {unknown} (known: {sorted(fields)})')
    values = {}
    for name, value in data.items():
        key = f'{where}: {name}'
        nested = {'weights': Weights, 'human_robot': HumanRobotConfig, 'solver': SolverConfig}
        if cls is OptimizationConfig and name in nested:
            values[name] = _build(nested[name], {} if value is None else value, key)
        else:
            values[name] = _check(cls, name, value, key)
    built = cls(**values)
    if cls is OptimizationConfig:
        for low, high in (('standing_travel', 'moving_travel'), ('within_reach', 'beyond_reach')):
            if not getattr(built, low) < getattr(built, high):
                raise ConfigError(f'{where}: {low} ({getattr(built, low):g}) must be below '
                                  f'{high} ({getattr(built, high):g})')
    return built


def _number(value, key, positive=False, nonnegative=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = ''
        # YAML 1.1 reads 1e-3 as a string; 1.0e-3 is a number.
        if isinstance(value, str) and re.fullmatch(r'\s*[-+]?\d+[eE][-+]?\d+\s*', value):
            hint = ' (a string: YAML needs a decimal point in exponents, e.g. 1.0e-3)'
        raise ConfigError(f'{key} must be a number, got {value!r}{hint}')
    if not math.isfinite(value):
        raise ConfigError(f'{key} must be finite, got {value!r}')
    if integer and int(value) != value:
        raise ConfigError(f'{key} must be an integer, got {value!r}')
    if positive and value <= 0:
        raise ConfigError(f'{key} must be positive, got {value!r}')
    if nonnegative and value < 0:
        raise ConfigError(f'{key} must not be negative, got {value!r}')
    return int(value) if integer else float(value)


def _check(cls, name, value, key):
    if cls is Weights:
        return _number(value, key, nonnegative=True)
    if cls is HumanRobotConfig:
        if name == 'form':
            if value not in HUMAN_ROBOT_FORMS:
                raise ConfigError(f'{key} must be one of {HUMAN_ROBOT_FORMS}, got {value!r}')
            return value
        if name == 'human_points':
            if value not in HUMAN_POINTS:
                raise ConfigError(f'{key} must be one of {HUMAN_POINTS}, got {value!r}')
            return value
        if name == 'planar':
            if not isinstance(value, bool):
                raise ConfigError(f'{key} must be true or false, got {value!r}')
            return value
        value = _number(value, key, positive=name == 'alpha', nonnegative=True)
        if name == 'human_share' and value > 1:
            raise ConfigError(f'{key} must be in [0, 1], got {value!r}')
        return value
    if cls is SolverConfig:
        if name == 'delta_channels':
            if value not in DELTA_CHANNELS:
                raise ConfigError(f'{key} must be one of {DELTA_CHANNELS}, got {value!r}')
            return value
        if name == 'warm_start_alignment':
            if value not in WARM_START_ALIGNMENTS:
                raise ConfigError(f'{key} must be one of {WARM_START_ALIGNMENTS}, got {value!r}')
            return value
        if name == 'cold_start':
            if value not in COLD_START_MODES:
                raise ConfigError(f'{key} must be one of {COLD_START_MODES}, got {value!r}')
            return value
        if name == 'carried_first_trial':
            if value not in CARRIED_FIRST_TRIALS:
                raise ConfigError(f'{key} must be one of {CARRIED_FIRST_TRIALS}, got {value!r}')
            return value
        if name in ('trial_steps', 'carried_trial_steps'):
            if isinstance(value, bool) or value not in TRIAL_STEP_COUNTS:
                raise ConfigError(f'{key} must be one of {TRIAL_STEP_COUNTS}, got {value!r}')
            return int(value)
        if name == 'method':
            if value not in SOLVER_METHODS:
                raise ConfigError(f'{key} must be one of {SOLVER_METHODS}, got {value!r}')
            return value
        if name == 'delta_knots':
            value = _number(value, key, nonnegative=True, integer=True)
            if value == 1:
                raise ConfigError(f'{key} must be 0 (per step) or at least 2, got 1')
            return value
        if name in ('speculative_step', 'robot_block'):
            if not isinstance(value, bool):
                raise ConfigError(f'{key} must be true or false, got {value!r}')
            return value
        if name == 'line_search':
            if value not in (None, 'strong_wolfe'):
                raise ConfigError(f"{key} must be 'strong_wolfe' or null, got {value!r}")
            return value
        if name in ('max_evaluations', 'wall_time', 'max_robot_step', 'exact_min_budget') \
                and value is None:
            return None
        integer = name in ('max_iterations', 'max_evaluations', 'history_size', 'joint_rounds',
                           'secant_steps', 'carried_cycles', 'carried_probes')
        return _number(value, key, positive=name not in ('damping', 'secant_steps', 'carried_cycles',
                                                         'carried_probes',
                                                         'carried_probes_min_budget'),
                       nonnegative=True, integer=integer)
    # OptimizationConfig scalars
    if name == 'smoothness':
        if value not in SMOOTHNESS_VARIANTS:
            raise ConfigError(f'{key} must be one of {SMOOTHNESS_VARIANTS}, got {value!r}')
        return value
    if name == 'delta_mode':
        if value not in DELTA_MODES:
            raise ConfigError(f'{key} must be one of {DELTA_MODES}, got {value!r}')
        return value
    if name == 'off_limb_states':
        if value not in OFF_LIMB_STATES:
            raise ConfigError(f'{key} must be one of {OFF_LIMB_STATES}, got {value!r}')
        return value
    if name == 'standing_lower_body':
        if value not in STANDING_LOWER_BODY:
            raise ConfigError(f'{key} must be one of {STANDING_LOWER_BODY}, got {value!r}')
        return value
    if name == 'warm_start_shift':
        return _number(value, key, nonnegative=True, integer=True)
    return _number(value, key, positive=name in ('alpha', 'base_position_control',
                                                       'off_limb_control', 'moving_travel',
                                                       'beyond_reach'),
                   nonnegative=True)
