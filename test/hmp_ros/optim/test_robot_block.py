"""The numpy robot block against MotionProblem.evaluate, autograd and the generic rows."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from hmp_ros.optim import gauss_newton
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.optim.problem import HumanTask, MotionProblem, RobotTask
from hmp_ros.optim.robot_block import RobotBlockCost, robot_block
from hmp_ros.scene.primitives import Box, Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX

PELVIS = KEY_POINT_INDEX['pelvis']


def crossing_problem(crossing, key_points, scene=None, config=None, horizon=None):
    """The crossing's robot block: the person held at their constant-velocity walk."""
    c = crossing
    horizon = horizon or c['horizon']       # the straight line meets the person mid-way
    config = config or OptimizationConfig.default().with_solver(method='gauss_newton')
    human = HumanTask(c['roll'], key_points, horizon, goal=c['base'][horizon - 1, PELVIS, :2],
                      goal_index=PELVIS)
    task = RobotTask(c['robot'], c['robot_start'], goal=c['robot_goal'], frame='body')
    problem = MotionProblem(config, human, task, scene=scene, dtype=torch.float64)
    with torch.no_grad():
        states = c['roll'](torch.zeros(horizon, 66))
    return problem.block(human_states=states)


def trajectories(problem, count, seed=0):
    """The straight line and ``count`` bent, fast ones (speed hinges and c_j active)."""
    rng = np.random.default_rng(seed)
    line = problem.straight_line().numpy()
    out = [line]
    for _ in range(count):
        bend = np.cumsum(rng.normal(0.0, 0.08, line.shape), axis=0)
        out.append(line + bend)
    return np.stack(out)


@pytest.fixture(params=['no scene', 'scene'])
def block_problem(request, walker_crossing, key_points):
    scene = None
    if request.param == 'scene':
        start = np.asarray(walker_crossing['robot_start'][:2])
        goal = np.asarray(walker_crossing['robot_goal'])
        middle = 0.5 * (start + goal)
        scene = Scene([Sphere([middle[0] + 0.3, middle[1], 0.3], 0.3),
                       Box([middle[0] - 0.4, middle[1] - 0.5, 0.4], [0.4, 0.3, 0.8])])
    return crossing_problem(walker_crossing, key_points, scene)


def test_costs_are_those_of_the_problem(block_problem):
    block = RobotBlockCost(block_problem)
    xs = trajectories(block_problem, 6)
    mine = block.value(xs)
    with torch.no_grad():
        theirs = [float(block_problem.evaluate({'x': torch.from_numpy(x)}).total) for x in xs]
    np.testing.assert_allclose(mine, theirs, rtol=1e-10)
    # Several terms are active on these trajectories, so the check covers them.
    with torch.no_grad():
        terms = block_problem.evaluate({'x': torch.from_numpy(xs[1])}).terms
    for name in ('robot_goal', 'robot_smoothness', 'robot_velocity', 'robot_speed', 'human_robot'):
        assert float(terms[name]) > 0, name
    assert mine.shape == (len(xs),)
    assert block.value(xs[0]).shape == ()


def test_gradient_is_autograds_and_rows_are_the_generic_ones(block_problem):
    block = RobotBlockCost(block_problem)
    layout = gauss_newton._solve_layout(block_problem, block_problem.config.solver)
    for x in trajectories(block_problem, 4, seed=1):
        cost, grad, rows, normal = block.linearise(x)
        generic = gauss_newton._linearise(block_problem, layout, None, torch.from_numpy(x))
        assert cost == pytest.approx(generic.cost, rel=1e-10)
        np.testing.assert_allclose(grad, generic.grad.numpy(), rtol=1e-8,
                                   atol=1e-8 * np.abs(grad).max())
        # The same residual rows, in the same order (goal, speed, margin).
        np.testing.assert_allclose(rows, generic.rows.numpy(), rtol=1e-10, atol=1e-12)
        assert rows.shape[0] > 3
        # rows^T rows, formed from the rows' structure
        np.testing.assert_allclose(normal, rows.T @ rows, rtol=1e-10, atol=1e-9)


def test_the_gradient_is_the_slope_of_the_cost(walker_crossing, key_points):
    problem = crossing_problem(walker_crossing, key_points)
    block = RobotBlockCost(problem)
    x = trajectories(problem, 1, seed=2)[1]
    _, grad, _, _ = block.linearise(x)
    eps = 1e-6
    direction = np.random.default_rng(3).normal(size=x.shape)
    slope = (block.value(x + eps * direction) - block.value(x - eps * direction)) / (2 * eps)
    assert slope == pytest.approx(float(grad @ direction.reshape(-1)), rel=1e-5)


def test_the_solve_with_the_block_goes_as_far_as_the_generic_one(walker_crossing, key_points):
    """The crossing's robot block (the straight line runs through the person): the
    numpy block against the torch path (``solver.robot_block: false``) and L-BFGS."""
    problem = crossing_problem(walker_crossing, key_points)
    result = problem.solve()
    generic_config = problem.config.with_solver(robot_block=False)
    generic = crossing_problem(walker_crossing, key_points, config=generic_config).solve()
    reference = problem.config.with_solver(method='lbfgs', max_iterations=300)
    lbfgs = crossing_problem(walker_crossing, key_points, config=reference).solve()
    assert not result.fell_back and not generic.fell_back
    assert result.cost_final < 0.25 * result.cost_initial
    assert result.cost_final <= generic.cost_final * 1.01
    assert result.cost_final <= lbfgs.cost_final * 1.01
    # The result's terms and trajectories are the problem's own at the point returned.
    with torch.no_grad():
        again = problem.evaluate({'x': result.variables['x']})
    assert float(again.total) == pytest.approx(result.cost_final, rel=1e-12)
    assert torch.equal(result.aux['robot_points'], again.aux['robot_points'])
    assert result.terms['human_robot'] == pytest.approx(float(again.terms['human_robot']))


def test_a_budgeted_block_solve_returns_an_evaluated_point(walker_crossing, key_points):
    config = OptimizationConfig.default().with_solver(wall_time=0.002)
    problem = crossing_problem(walker_crossing, key_points, config=config)
    result = problem.solve()
    assert result.status == 'time_budget' and result.iterations >= 1
    with torch.no_grad():
        again = problem.evaluate({'x': result.variables['x']})
    assert float(again.total) == pytest.approx(result.cost_final, rel=1e-12)


def test_applies_to_robot_blocks_only(walker_crossing, key_points):
    problem = crossing_problem(walker_crossing, key_points)
    assert robot_block(problem) is not None
    c = walker_crossing
    human = HumanTask(c['roll'], key_points, c['horizon'], goal=c['base'][-1, PELVIS, :2],
                      goal_index=PELVIS)
    task = RobotTask(c['robot'], c['robot_start'], goal=c['robot_goal'], frame='body')
    joint = MotionProblem(problem.config, human, task, dtype=torch.float64)
    assert robot_block(joint) is None                       # the person optimised too
    paper = problem.config.replace(human_robot=dataclasses.replace(
        problem.config.human_robot, form='paper'))
    assert robot_block(MotionProblem(paper, human, task, dtype=torch.float64).block(
        human_states=problem._fixed_human['states'])) is None
    with pytest.raises(ValueError, match='robot block'):
        RobotBlockCost(joint)


def test_a_robot_at_rest_at_its_goal_stops_once_the_damping_is_at_its_cap(walker_crossing,
                                                                          key_points):
    # Far from the person and already at its goal, the robot's cost is zero and no
    # step lowers it: the damping grows to MU_MAX, where a retry would try the same
    # candidates again, so the solve stops there instead of at MAX_RETRIES.
    c = dict(walker_crossing)
    c['robot_start'] = np.array([20.0, 20.0, 0.0])
    c['robot_goal'] = c['robot_start'][:2]
    problem = crossing_problem(c, key_points)
    result = problem.solve()
    assert result.status == 'stalled' and result.iterations == 1     # the step refused
    assert result.cost_final == pytest.approx(0.0, abs=1e-12)
    damping = problem.config.solver.damping
    growth = gauss_newton.BLOCK_DAMPINGS[-1] * gauss_newton.MU_GROWTH
    trials = 1 + math.ceil(math.log(gauss_newton.MU_MAX / damping) / math.log(growth))
    assert trials < gauss_newton.MAX_RETRIES
    assert result.evaluations == 1 + trials       # the linearisation, then the trials
