"""The timed cycles: prediction only, goal-directed, joint human-robot, and their references.

Every cycle runs the project's online code as a node would: frames are fed
to an :class:`~hmp_ros.online.OnlinePredictor` with their stamps, one frame
per cycle, and the times are those the online code measures itself
(``Prediction.predict_time`` / ``solve_time``, ``RobotPlan``'s), or, for the
prediction-only cycles, the wall time of one ``predict_people`` call (the
core's cycle for several people: every ready person in one batched pass).

The reference solves rebuild, for a subsample of the cycles, the exact
problem the online solver had (same history, same rollout, same costs; built
as :meth:`OnlinePredictor._solve` and :meth:`JointPlanner.plan` build it) and
solve it with L-BFGS from a cold start, after the timed cycles (so they do
not disturb them).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
import torch

from .. import state as state_layout
from ..kinematics import HumanModel
from ..model.predictor import MotionPredictor
from ..online import OnlinePredictor
from ..optim.config import OptimizationConfig
from ..optim.problem import HumanTask, MotionProblem, RobotTask, observed_base_travel
from ..skeleton import KEY_POINT_INDEX
from .data import Clip

Progress = Callable[[str], None]


def _quiet(_message: str) -> None:
    pass


def _key_points_fn(human: HumanModel):
    return lambda states: human.torch_key_points(states, 'expmap')


def _start_points(human: HumanModel, history: np.ndarray, dtype) -> torch.Tensor:
    with torch.no_grad():
        return human.torch_key_points(torch.as_tensor(history[-1:], dtype=dtype), 'expmap')[0]


# ------------------------------------------------------------ prediction only
@dataclass
class PredictRun:
    people: int
    cycle_ms: List[float] = field(default_factory=list)     # predict_people() of everyone
    sequential_ms: List[float] = field(default_factory=list)   # step() per person (extra)
    clips: int = 0


def predict_cycles(predictor: MotionPredictor, clips: Sequence[Clip], people: int,
                   max_cycles: int, offset: int, horizon: int = 30,
                   progress: Progress = _quiet) -> PredictRun:
    """``people`` person ids fed the same clip, person p ``p * offset`` frames ahead.

    A cycle (one per frame once every history spans the network's second) is
    one :meth:`OnlinePredictor.predict_people` of all of them (whole
    predictions: states, key points, stamps). Also timed, as an extra:
    ``step`` for every person in turn.
    """
    run = PredictRun(people)
    ids = [f'person{p}' for p in range(people)]
    offsets = [p * offset for p in range(people)]
    per_clip = max(1, math.ceil(max_cycles / max(1, len(clips))))
    for n, clip in enumerate(clips):
        usable = len(clip) - offsets[-1]
        if usable <= predictor.observed:
            continue
        online = OnlinePredictor(predictor, human=clip.human, horizon=horizon, optimise=False)
        done = 0
        for i in range(usable):
            stamp = int(clip.stamps_ns[i])
            for pid, off in zip(ids, offsets):
                online.add(stamp, clip.states[i + off], pid)
            if not online.ready(ids[0]):
                continue
            start = time.perf_counter()
            predictions = online.predict_people(ids)
            run.cycle_ms.append((time.perf_counter() - start) * 1e3)
            assert len(predictions) == people
            start = time.perf_counter()
            for pid in ids:
                online.step(person=pid)
            run.sequential_ms.append((time.perf_counter() - start) * 1e3)
            done += 1
            if done >= per_clip:
                break
        run.clips += 1
        progress(f'predict x{people}: clip {n + 1}/{len(clips)} ({clip.name}), '
                 f'{len(run.cycle_ms)} cycles')
    return run


# ------------------------------------------------------------------ goal cycles
@dataclass
class GoalProblem:
    """One goal cycle as the online solver saw it, kept for the reference solve."""

    clip: str
    frame: int
    history: np.ndarray          # (observed, 66) exp-map history the cycle read
    human: HumanModel
    goal: np.ndarray             # (3,)
    goal_index: int
    horizon: int
    gn_cost: float               # the online (warm-started, budgeted) solve's final cost
    gn_cost_initial: float
    gn_solve_ms: float
    warm_started: bool
    network_urdf: np.ndarray     # (T, 66): the cycle's own network prediction


@dataclass
class GoalRun:
    cycle_ms: List[float] = field(default_factory=list)     # predict_time + solve_time
    solve_ms: List[float] = field(default_factory=list)
    predict_ms: List[float] = field(default_factory=list)
    goal_error: List[float] = field(default_factory=list)   # m, of what would be published
    network_goal_error: List[float] = field(default_factory=list)   # m, unoptimised prediction
    iterations: List[int] = field(default_factory=list)
    linearisations: List[int] = field(default_factory=list)   # backward passes per cycle
    status: Counter = field(default_factory=Counter)
    fell_back: int = 0
    not_optimised: int = 0
    warm_started: int = 0
    clips: int = 0
    problems: List[GoalProblem] = field(default_factory=list)
    # The preparation phase after each cycle (OnlinePredictor.prepare), when it ran:
    # not in cycle_ms (it follows the publication), in compute_ms (cycle + preparation).
    prepare_ms: List[float] = field(default_factory=list)
    compute_ms: List[float] = field(default_factory=list)

    def extend(self, other: 'GoalRun') -> None:
        """Append ``other``'s cycles, clips and problems (a run made clip by clip)."""
        for f in dataclasses.fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if isinstance(mine, Counter):
                mine.update(theirs)
            elif isinstance(mine, list):
                mine.extend(theirs)
            else:
                setattr(self, f.name, mine + theirs)


def goal_cycles(predictor: MotionPredictor, clips: Sequence[Clip], config: OptimizationConfig,
                max_cycles: int, horizon: int = 30, reference_every: int = 0,
                progress: Progress = _quiet, label: str = 'goal',
                prepare: bool = True, stride: int = 1, first_count: int = 0) -> GoalRun:
    """Stream every clip into an ``OnlinePredictor(optimise=True)``; each cycle
    the goal is the true position of the clip's goal key point at frame
    t + horizon (the end of the predicted horizon), as a probe would send it.

    Cycles run from the clip's ``first_cycle`` (once the history is full) while
    the goal frame exists, at most ``ceil(max_cycles / clips)`` per clip.
    Every ``reference_every``-th cycle (0: none) is kept as a :class:`GoalProblem`.
    With ``prepare`` each cycle is followed, after its prediction is out, by the
    predictor's preparation phase (:meth:`OnlinePredictor.prepare`), timed apart.
    ``stride`` n: a cycle on every n-th frame only (a node at rate / n Hz; every
    frame still enters the history), so each warm start is n frames old.
    ``first_count``: the cycles already run before these clips (a run made clip
    by clip keeps the same references as one over all of them).
    """
    if stride < 1:
        raise ValueError(f'stride must be at least 1, got {stride}')
    run = GoalRun()
    per_clip = max(1, math.ceil(max_cycles / max(1, len(clips))))
    count = first_count
    for n, clip in enumerate(clips):
        online = OnlinePredictor(predictor, human=clip.human, horizon=horizon, config=config,
                                 optimise=True, goal_key_point=clip.goal_key_point)
        goals = clip.goal_points()
        goal_index = KEY_POINT_INDEX[clip.goal_key_point]
        done = 0
        previous = None           # the frame of the clip's last cycle
        for i in range(len(clip) - horizon):      # the goal frame i + horizon exists
            online.add(int(clip.stamps_ns[i]), clip.states[i])
            if i < clip.first_cycle or not online.ready() \
                    or (previous is not None and i - previous < stride):
                continue
            previous = i
            goal = goals[i + horizon]
            online.set_goal(goal)
            prediction = online.step()
            cycle_ms = (prediction.predict_time + prediction.solve_time) * 1e3
            run.cycle_ms.append(cycle_ms)
            started = time.perf_counter()
            prepared = prepare and online.prepare()
            prepare_ms = (time.perf_counter() - started) * 1e3 if prepared else 0.0
            if prepared:
                run.prepare_ms.append(prepare_ms)
            run.compute_ms.append(cycle_ms + prepare_ms)
            run.solve_ms.append(prediction.solve_time * 1e3)
            run.predict_ms.append(prediction.predict_time * 1e3)
            run.goal_error.append(float(prediction.goal_error))
            network_points = clip.human.key_points(prediction.network_states_urdf[-1:])
            run.network_goal_error.append(float(np.linalg.norm(network_points[0, goal_index] - goal)))
            summary = prediction.solver or {}
            run.iterations.append(int(summary.get('iterations', 0)))
            run.linearisations.append(int(summary.get('linearisations', 0)))
            run.status[summary.get('status', 'none')] += 1
            run.fell_back += int(prediction.fell_back)
            run.not_optimised += int(not prediction.optimised)
            run.warm_started += int(prediction.warm_started)
            if reference_every and count % reference_every == 0 and summary:
                _, history_urdf = online.history()
                run.problems.append(GoalProblem(
                    clip.name, i, state_layout.urdf_to_expmap(history_urdf, time_axis=0),
                    clip.human, goal.copy(), goal_index, horizon, float(summary['cost_final']),
                    float(summary['cost_initial']), prediction.solve_time * 1e3,
                    prediction.warm_started, prediction.network_states_urdf.copy()))
            count += 1
            done += 1
            if done >= per_clip:
                break
        run.clips += 1
        progress(f'{label}: clip {n + 1}/{len(clips)} ({clip.name}), {len(run.cycle_ms)} cycles')
    return run


def build_goal_problem(predictor: MotionPredictor, problem: GoalProblem,
                       config: OptimizationConfig):
    """(MotionProblem, network prediction (T, 66) float64) of a kept goal cycle,
    built as :meth:`OnlinePredictor._solve` builds it."""
    rollout = predictor.prepare(problem.history)
    network = rollout.predict(problem.horizon).detach().cpu().to(torch.float64)
    task = HumanTask(rollout, _key_points_fn(problem.human), problem.horizon, goal=problem.goal,
                     goal_index=problem.goal_index,
                     start_points=_start_points(problem.human, problem.history, predictor.dtype),
                     batched=True, reference_states=network,
                     base_travel=float(observed_base_travel(problem.history)))
    return MotionProblem(config, task, dtype=predictor.dtype), network


def solve_goal_reference(predictor: MotionPredictor, problem: GoalProblem,
                         config: OptimizationConfig) -> Dict[str, float]:
    """Solve a kept goal cycle's problem with ``config`` (L-BFGS) from a cold start.

    ``ms`` covers building the task and problem and the solve, as the online
    ``solve_time`` does (the rollout's encoding and the plain prediction are
    outside both).
    """
    rollout = predictor.prepare(problem.history)
    network = rollout.predict(problem.horizon).detach().cpu().to(torch.float64)
    start = time.perf_counter()
    task = HumanTask(rollout, _key_points_fn(problem.human), problem.horizon, goal=problem.goal,
                     goal_index=problem.goal_index,
                     start_points=_start_points(problem.human, problem.history, predictor.dtype),
                     batched=True, reference_states=network,
                     base_travel=float(observed_base_travel(problem.history)))
    motion_problem = MotionProblem(config, task, dtype=predictor.dtype)
    result = motion_problem.solve(None)
    elapsed = time.perf_counter() - start
    with torch.no_grad():
        points = problem.human.torch_key_points(result.aux['states'].detach().to(torch.float64),
                                                'expmap').numpy()
    network_urdf = state_layout.expmap_to_urdf(network.numpy())
    return {'cost': float(result.cost_final), 'ms': elapsed * 1e3, 'status': result.status,
            'iterations': int(result.iterations), 'evaluations': int(result.evaluations),
            'fell_back': bool(result.fell_back),
            'goal_error': float(np.linalg.norm(points[-1, problem.goal_index] - problem.goal)),
            'network_mismatch': float(np.abs(network_urdf - problem.network_urdf).max())}


# ----------------------------------------------------------------- joint cycles
@dataclass
class JointProblem:
    """One planning cycle of the closed loop, kept for the reference solve."""

    clip: str
    frame: int
    history: np.ndarray          # (observed, 66) exp-map
    human: HumanModel
    robot_q: np.ndarray          # (nq,) robot state the plan started from
    robot_goal: np.ndarray
    horizon: int
    gn_cost: float
    gn_solve_ms: float
    stopped: bool
    network_urdf: np.ndarray
    # The person as the plan's robot solve held them (human_robot.human_share 0, the
    # default: the person first, then the robot against them): URDF states, and
    # whether they are the person's own solve (else the network's prediction).
    person_urdf: Optional[np.ndarray] = None
    person_optimised: bool = False


@dataclass
class JointRun:
    cycle_ms: List[float] = field(default_factory=list)     # plan.solve_time + predict_time
    solve_ms: List[float] = field(default_factory=list)
    collisions: int = 0                                     # closed-loop collision frames, summed
    clips_with_collision: int = 0
    min_distance: List[float] = field(default_factory=list)
    stops: int = 0
    not_clear: int = 0
    status: Counter = field(default_factory=Counter)
    clips: int = 0
    problems: List[JointProblem] = field(default_factory=list)


def joint_cycles(predictor: MotionPredictor, clips: Sequence[Clip], config: OptimizationConfig,
                 robot, frame: str = 'body', horizon: int = 60, plan_rate_hz: float = 10.0,
                 budget: float = 0.08, references_per_clip: int = 0, crossing_s: float = 2.0,
                 progress: Progress = _quiet) -> JointRun:
    """The closed-loop crossing (:func:`hmp_ros.evaluation.closed_loop.run_closed_loop`)
    on every clip; ``references_per_clip`` plans, evenly spread over the
    crossing (the first ``2 crossing_s`` seconds of planning), are kept."""
    from ..evaluation.closed_loop import run_closed_loop
    from ..robot_plan import JointPlanner

    run = JointRun()
    for n, clip in enumerate(clips):
        online = OnlinePredictor(predictor, human=clip.human, config=config)
        planner = JointPlanner(online, robot, config=config, horizon=horizon, frame=frame)
        loop = run_closed_loop(clip.stamps_ns, clip.states, clip.human, planner,
                               plan_rate_hz=plan_rate_hz, crossing_s=crossing_s, budget=budget)
        for plan in loop.plans:
            run.cycle_ms.append((plan.solve_time + plan.predict_time) * 1e3)
            run.solve_ms.append(plan.solve_time * 1e3)
            run.status[plan.solver.get('status', 'none')] += 1
        metrics = loop.metrics
        run.collisions += int(metrics['collision_frames'])
        run.clips_with_collision += int(bool(metrics['collision']))
        run.min_distance.append(float(metrics['min_distance']))
        run.stops += int(metrics['stops'])
        run.not_clear += int(metrics['not_clear'])
        run.clips += 1
        if references_per_clip and loop.plans:
            first = loop.plan_frames[0]
            crossing = [j for j, f in enumerate(loop.plan_frames)
                        if f < first + 2 * crossing_s * online.rate]
            for j in _spread_indices(crossing, references_per_clip):
                frame_index = loop.plan_frames[j]
                plan = loop.plans[j]
                run.problems.append(JointProblem(
                    clip.name, frame_index, _history_at(predictor, clip, frame_index),
                    clip.human, loop.robot_q[frame_index].copy(), planner.goal, horizon,
                    float(plan.solver['cost_final']), plan.solve_time * 1e3, plan.stopped,
                    plan.human.network_states_urdf.copy(),
                    None if config.human_robot.human_share else plan.human.states_urdf.copy(),
                    bool(plan.human.optimised)))
        progress(f'joint: clip {n + 1}/{len(clips)} ({clip.name}), {len(loop.plans)} plans, '
                 f'{metrics["collision_frames"]} collision frames')
    return run


def _spread_indices(items: Sequence[int], most: int) -> List[int]:
    if len(items) <= most:
        return list(items)
    picks = np.unique(np.linspace(0, len(items) - 1, most).round().astype(int))
    return [items[i] for i in picks]


def _history_at(predictor: MotionPredictor, clip: Clip, frame: int) -> np.ndarray:
    """The exp-map history an OnlinePredictor holds after frames .. ``frame`` of the clip."""
    online = OnlinePredictor(predictor, human=clip.human)
    for i in range(max(0, frame - predictor.observed - 4), frame + 1):
        online.add(int(clip.stamps_ns[i]), clip.states[i])
    _, history_urdf = online.history()
    return state_layout.urdf_to_expmap(history_urdf, time_axis=0)


def solve_joint_reference(predictor: MotionPredictor, robot, problem: JointProblem,
                          config: OptimizationConfig, frame: str = 'body',
                          person_free: bool = False) -> Dict[str, float]:
    """Solve a kept plan's problem (built as :meth:`JointPlanner.plan` builds it)
    with ``config`` from a cold start (delta = 0, the robot's straight line).

    Where the plan held the person (``problem.person_urdf``: a share of c_j of 0,
    the default; the person is predicted first and the robot makes the room), that
    is the robot's trajectory alone against the person as the plan had them.
    ``person_free``: the joint problem of delta and x instead, the person pushed by
    c_j too (block-coordinate descent's limit with a share of 1), a lower bound
    that the plan's rule does not seek.

    ``ms`` is the solve alone, as ``RobotPlan.solve_time``.
    """
    rollout = predictor.prepare(problem.history)
    network = rollout.predict(problem.horizon).detach()
    task = HumanTask(rollout, _key_points_fn(problem.human), problem.horizon, goal=None,
                     start_points=_start_points(problem.human, problem.history, predictor.dtype),
                     batched=True, reference_states=network,
                     base_travel=float(observed_base_travel(problem.history)))
    robot_task = RobotTask(robot, problem.robot_q, goal=problem.robot_goal, frame=frame,
                           step_time=1.0 / predictor.rate)
    motion_problem = MotionProblem(config, task, robot_task, dtype=predictor.dtype)
    held = problem.person_urdf is not None and not person_free
    if held:
        person = network if not problem.person_optimised else torch.as_tensor(
            state_layout.urdf_to_expmap(problem.person_urdf, time_axis=0), dtype=predictor.dtype)
        motion_problem = motion_problem.block(human_states=person)
    start = time.perf_counter()
    result = motion_problem.solve(None)
    elapsed = time.perf_counter() - start
    network_urdf = state_layout.expmap_to_urdf(network.double().numpy())
    return {'cost': float(result.cost_final), 'ms': elapsed * 1e3, 'status': result.status,
            'iterations': int(result.iterations), 'evaluations': int(result.evaluations),
            'fell_back': bool(result.fell_back), 'person_held': held,
            'network_mismatch': float(np.abs(network_urdf - problem.network_urdf).max())}


def reference_config(config: OptimizationConfig, max_iterations: int = 100) -> OptimizationConfig:
    """Today's solver run to convergence: L-BFGS, no wall-time limit."""
    return config.with_solver(method='lbfgs', wall_time=None, max_iterations=max_iterations)
