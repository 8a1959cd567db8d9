"""The L-BFGS solver: convergence, budgets, warm start and the fallback guard,
on real problems (a GRU rollout, the human kinematics, real cost terms)."""

import math
import time

import numpy as np
import pytest
import torch

from hmp_ros.optim import HumanTask, MotionProblem, OptimizationConfig, WarmStart, solve
from hmp_ros.optim.config import SolverConfig
from hmp_ros.optim.experiments import optimize_goal_obstacle
from hmp_ros.optim.rollouts import ConstantVelocityRollout
from hmp_ros.scene import Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX

torch.set_num_threads(1)
WRIST = KEY_POINT_INDEX['rWrist']
PELVIS = KEY_POINT_INDEX['pelvis']
# The reference solver, with the paper's plain c_c = ||delta||^2 (the toy network
# reaches goals half a metre off only through the base).
CONFIG = OptimizationConfig().with_solver(method="lbfgs").replace(base_position_control=1.0)


def wrist_goal(roll, key_points, horizon, offset=(0.1, -0.2, 0.35)):
    with torch.no_grad():
        p = key_points(roll(torch.zeros(horizon, 66, dtype=torch.float64)))
    return (p[-1, WRIST] + torch.tensor(offset, dtype=torch.float64)).numpy()


def goal_problem(roll, key_points, horizon, goal, config=CONFIG, index=WRIST):
    task = HumanTask(roll, key_points, horizon, goal=goal, goal_index=index)
    return MotionProblem(config, task, dtype=torch.float64)


def test_converges_and_reaches_the_goal(standing_gru, key_points):
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 20)
    roll.calls = 0
    result = goal_problem(roll, key_points, 20, goal).solve()
    assert result.status == 'converged' and not result.fell_back
    assert result.cost_final < 1e-3 * result.cost_initial
    wrist = key_points(result.aux['states'])[-1, WRIST]
    assert float((wrist - torch.tensor(goal)).norm()) < 0.005
    # one rollout per evaluation; the solution's states come from its own evaluation
    assert roll.calls == result.evaluations
    assert set(result.terms) == {'control', 'goal'}


def test_plain_scalar_objective():
    target = torch.tensor([1.0, -2.0], dtype=torch.float64)
    result = solve(lambda v: ((v['y'] - target) ** 2).sum(), {'y': torch.zeros(2, dtype=torch.float64)})
    assert result.status == 'converged'
    torch.testing.assert_close(result.variables['y'], target)


def test_iteration_and_evaluation_budgets(standing_gru, key_points):
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 20)
    cfg = CONFIG.with_solver(max_iterations=2)
    result = goal_problem(roll, key_points, 20, goal, cfg).solve()
    assert result.status == 'max_iterations' and result.iterations == 2 and not result.fell_back
    cfg = CONFIG.with_solver(max_evaluations=3)
    result = goal_problem(roll, key_points, 20, goal, cfg).solve()
    assert result.status == 'max_evaluations' and result.evaluations == 3
    assert result.cost_final <= result.cost_initial  # the best point so far is kept


def test_wall_time_budget(walking_gru, key_points):
    roll, _ = walking_gru
    horizon = 60
    goal = wrist_goal(roll, key_points, horizon, offset=(0.5, 0.3, 0.4))
    # A budget of several evaluations as this machine runs now (it may be loaded).
    probe = goal_problem(roll, key_points, horizon, goal, CONFIG)
    start = time.perf_counter()
    with torch.enable_grad():
        probe.evaluate({'delta': torch.zeros(horizon, 66, dtype=torch.float64, requires_grad=True)}
                       ).total.backward()
    budget = max(0.08, 6 * (time.perf_counter() - start))
    cfg = CONFIG.with_solver(wall_time=budget, max_iterations=10_000)
    result = goal_problem(roll, key_points, horizon, goal, cfg).solve()
    assert result.status == 'time_budget' and not result.fell_back
    assert result.evaluations >= 2
    assert result.wall_time < 1.5 * budget
    assert result.cost_final <= result.cost_initial


def test_warm_start_helps_on_the_shifted_problem(make_gru, make_history, key_points):
    horizon = 30
    hist = make_history(speed=0.03)
    roll = make_gru(hist)
    goal = wrist_goal(roll, key_points, horizon, offset=(0.3, 0.4, 0.3))
    first = goal_problem(roll, key_points, horizon, goal).solve()
    assert first.status == 'converged'
    warm = WarmStart(shift=1)
    warm.update(first.variables)

    # One frame later the person has followed the optimised prediction.
    next_hist = np.concatenate((hist, first.aux['states'][:1].numpy()))
    roll_next = make_gru(next_hist)
    problem = goal_problem(roll_next, key_points, horizon, goal)
    cold = problem.solve()
    hot = problem.solve(warm.initial(horizon))
    assert not hot.fell_back and not cold.fell_back
    assert hot.cost_initial < 0.05 * cold.cost_initial
    assert hot.evaluations < cold.evaluations, (hot.evaluations, cold.evaluations)
    assert hot.cost_final <= cold.cost_final * 1.01 + 1e-9


def test_warm_start_shifts_and_pads():
    warm = WarmStart(shift=2)
    assert warm.initial(4) is None
    delta = torch.arange(5 * 2, dtype=torch.float64).reshape(5, 2)
    x = torch.arange(5 * 3, dtype=torch.float64).reshape(5, 3)
    warm.update({'delta': delta, 'x': x})
    out = warm.initial(4)
    torch.testing.assert_close(out['delta'], torch.cat((delta[2:], torch.zeros(1, 2, dtype=torch.float64))))
    torch.testing.assert_close(out['x'], torch.cat((x[2:], x[-1:])))
    # a shorter horizon truncates, a longer one pads further
    assert warm.initial(2)['x'].shape == (2, 3)
    assert torch.equal(warm.initial(6)['x'][-3:], x[-1:].expand(3, 3))
    # nothing left of the previous plan: the current robot state pads x
    warm.shift = 7
    out = warm.initial(3, robot_state=torch.tensor([9.0, 8.0, 7.0]))
    assert torch.equal(out['x'], torch.tensor([[9.0, 8.0, 7.0]] * 3, dtype=torch.float64))
    assert torch.equal(out['delta'], torch.zeros(3, 2, dtype=torch.float64))
    with pytest.raises(ValueError):
        WarmStart(shift=-1)


def test_warm_start_by_lag_keeps_delta_at_its_steps_to_the_end():
    warm = WarmStart(shift=2)
    delta = torch.arange(5 * 2, dtype=torch.float64).reshape(5, 2)
    x = torch.arange(5 * 3, dtype=torch.float64).reshape(5, 3)
    warm.update({'delta': delta, 'x': x})
    out = warm.initial(5, alignment='lag')
    torch.testing.assert_close(out['delta'], delta)                 # same horizon: as it was
    torch.testing.assert_close(out['x'], torch.cat((x[2:], x[-1:].expand(2, 3))))   # x in time
    torch.testing.assert_close(warm.initial(3, alignment='lag')['delta'], delta[2:])
    longer = warm.initial(7, alignment='lag')['delta']              # reaching further back
    torch.testing.assert_close(longer, torch.cat((delta[:1].expand(2, 2), delta)))
    warm.shift = 5                                                  # older than its horizon
    assert torch.equal(warm.initial(5, alignment='lag')['delta'], torch.zeros(5, 2, dtype=torch.float64))
    with pytest.raises(ValueError, match='alignment'):
        warm.initial(5, alignment='steps')


def test_warm_start_goal_rows_by_lag_or_shifted_with_delta():
    warm = WarmStart(shift=2)
    delta = torch.zeros(5, 2, dtype=torch.float64)
    rows = torch.arange(3 * 5 * 2, dtype=torch.float64).reshape(3, 10)
    assert warm.initial_goal_rows(4) is None
    warm.update({'delta': delta}, rows)
    blocks = rows.reshape(3, 5, 2)
    out = warm.initial_goal_rows(4).reshape(3, 4, 2)         # 'time', the class's default
    # block t seeds step t + 2 of the old solution; past the old end, the last block
    torch.testing.assert_close(out[:, :3], blocks[:, 2:])
    torch.testing.assert_close(out[:, 3], blocks[:, -1])
    # by lag: block t has as many steps to the end as old block t + 1 (horizon 4
    # against 5), whatever the shift
    lag = warm.initial_goal_rows(4, alignment='lag').reshape(3, 4, 2)
    torch.testing.assert_close(lag, blocks[:, 1:])
    torch.testing.assert_close(warm.initial_goal_rows(5, alignment='lag').reshape(3, 5, 2), blocks)
    longer = warm.initial_goal_rows(7, alignment='lag').reshape(3, 7, 2)   # lags beyond: the first
    torch.testing.assert_close(longer[:, 2:], blocks)
    torch.testing.assert_close(longer[:, :2], blocks[:, :1].expand(-1, 2, -1))
    with pytest.raises(ValueError, match='alignment'):
        warm.initial_goal_rows(4, alignment='steps')
    for alignment in ('lag', 'time'):                     # nothing of the old horizon left
        assert warm.initial_goal_rows(4, shift=9, alignment=alignment) is None
    warm.update({'delta': delta}, rows[:, :6])            # rows over another layout (knots)
    assert warm.initial_goal_rows(4) is None
    warm.update({'delta': delta}, rows)
    # rows carried twice in a row (no linearisation since): not a third time with max_age 2
    warm.update({'delta': delta}, rows, linearised=False)
    assert warm.initial_goal_rows(4, max_age=2) is not None
    warm.update({'delta': delta}, rows, linearised=False)
    assert warm.initial_goal_rows(4, max_age=2) is None and warm.initial_goal_rows(4) is not None
    warm.update({'delta': delta}, rows, linearised=True)
    assert warm.initial_goal_rows(4, max_age=2) is not None
    warm.reset()
    assert warm.initial_goal_rows(4) is None


def human_in_a_ball(key_points):
    # float32 like the network; a person walking inside a ball of 1 m radius
    s0 = np.zeros(66)
    s0[2] = 0.8
    v = np.zeros(66)
    v[0] = 0.02
    roll = ConstantVelocityRollout(s0, v, dtype=torch.float32)
    return roll, Scene([Sphere([0.0, 0.0, 0.8], 1.0, name='ball')])


def test_fallback_on_an_overflowing_obstacle_cost(key_points):
    # exp(-alpha * SDF) overflows float32 deep inside an obstacle with a large alpha:
    # the cost is inf from the first evaluation, and the guard returns delta = 0.
    roll, scene = human_in_a_ball(key_points)
    goal = np.array([1.5, 0.0, 0.8])
    cfg = CONFIG.replace(alpha=500.0)
    states, result = optimize_goal_obstacle(roll, key_points, goal, PELVIS, scene, 15, cfg,
                                            dtype=torch.float32)
    assert result.fell_back and result.status == 'fallback'
    assert 'non-finite cost' in result.reason
    assert not math.isfinite(result.cost_initial)
    assert torch.equal(result.variables['delta'], torch.zeros(15, 66))
    torch.testing.assert_close(states, roll(torch.zeros(15, 66)))  # the unoptimised prediction


def test_fallback_when_the_cost_turns_non_finite_mid_run(key_points):
    # The goal lies deep inside a ball whose potential is negligible (lambda_3 tiny)
    # until exp() overflows: finite at the start, inf once the optimiser gets there.
    s0 = np.zeros(66)
    s0[2] = 0.8
    roll = ConstantVelocityRollout(s0, dtype=torch.float32)
    scene = Scene([Sphere([1.0, 0.0, 0.8], 0.6, name='ball')])
    cfg = CONFIG.replace(alpha=400.0).with_weights(obstacle=1e-30, control=1.0)
    goal = np.array([1.0, 0.0, 0.8])
    states, result = optimize_goal_obstacle(roll, key_points, goal, PELVIS, scene, 10, cfg,
                                            dtype=torch.float32)
    assert math.isfinite(result.cost_initial)
    assert result.fell_back and 'non-finite' in result.reason and result.evaluations >= 1
    assert torch.equal(result.variables['delta'], torch.zeros(10, 66))


def test_fallback_on_divergence(standing_gru, key_points):
    # Without a line search and with a huge step, L-BFGS overshoots: the final
    # cost exceeds the initial one and the guard returns the unoptimised prediction.
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 10)
    cfg = CONFIG.with_solver(line_search=None, lr=1e4, max_iterations=3)
    result = goal_problem(roll, key_points, 10, goal, cfg).solve()
    assert result.fell_back and result.reason.startswith('diverged')
    assert result.cost_final == pytest.approx(result.cost_initial)  # delta = 0 is the start
    assert torch.equal(result.variables['delta'], torch.zeros(10, 66, dtype=torch.float64))


def test_bad_inputs():
    with pytest.raises(ValueError, match='init is empty'):
        solve(lambda v: torch.zeros(()), {})
    with pytest.raises(ValueError, match='fallback variables'):
        solve(lambda v: torch.zeros(()), {'a': torch.zeros(1)}, {'b': torch.zeros(1)})
    with pytest.raises(ValueError, match='scalar cost'):
        solve(lambda v: v['a'] * 2, {'a': torch.zeros(3)}, config=SolverConfig())


def test_warm_start_expects_the_goal_point_carried_on():
    warm = WarmStart(shift=2)
    assert warm.initial_goal_point() is None
    track = torch.tensor([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.3, 0.1, 1.0]])
    warm.update({'delta': torch.zeros(3, 66)}, goal_track=track)
    # the last point, on at the last step's velocity for the two frames shifted
    torch.testing.assert_close(warm.initial_goal_point(),
                               torch.tensor([0.7, 0.3, 1.0], dtype=torch.float64))
    torch.testing.assert_close(warm.initial_goal_point(shift=0), track[-1].double())
    warm.reset()
    assert warm.initial_goal_point() is None
