"""Each cost term: its value on a hand-computed case and its gradient against
finite differences (float64), including through the network-like rollout
and through Pinocchio for the robot terms."""

import math

import numpy as np
import pytest
import torch

from hmp_ros.resources import config_path
from hmp_ros.robot import RobotModel
from hmp_ros.scene import Box, Scene, Sphere
from hmp_ros.optim import costs

torch.set_num_threads(1)
D = torch.float64


def rand(*shape, seed=0, scale=1.0):
    return torch.tensor(np.random.default_rng(seed).normal(scale=scale, size=shape), dtype=D,
                        requires_grad=True)


def val(t):
    return float(t.detach())


def gradcheck(fn, *inputs):
    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-5, rtol=1e-4)


def test_control_cost():
    delta = rand(4, 66)
    assert val(costs.control_cost(delta).detach()) == pytest.approx(float((delta.detach() ** 2).sum()))
    gradcheck(costs.control_cost, delta)


def test_goal_cost_3d_and_planar():
    p = torch.tensor([1.0, 2.0, 3.0], dtype=D, requires_grad=True)
    assert val(costs.goal_cost(p, [1.0, 0.0, 1.0])) == pytest.approx(8.0)
    assert val(costs.goal_cost(p, [0.0, 2.0])) == pytest.approx(1.0)  # x-y only
    gradcheck(lambda q: costs.goal_cost(q, [0.3, -0.2, 0.5]), p)
    with pytest.raises(ValueError, match='2- or 3-D target'):
        costs.goal_cost(p, [1.0])


def test_goal_cost_through_rollout_and_kinematics(human, make_gru, make_history):
    # c_g(delta) = ||phi_FK(f(delta)_T) - p*||^2: the full chain the solver differentiates
    roll = make_gru(make_history(speed=0.02))
    target = torch.tensor([0.5, 0.2, 1.2], dtype=D)
    fn = lambda d: costs.goal_cost(human.torch_key_points(roll(d))[-1, 2], target)
    gradcheck(fn, rand(6, 66, seed=3, scale=0.01))


def test_arc_lengths():
    pts = torch.tensor([[[0.0, 0, 0]], [[3.0, 4, 0]], [[3.0, 4, 0]], [[3.0, 4, 2]]], dtype=D)
    np.testing.assert_allclose(costs.arc_lengths(pts).numpy()[:, 0], [5.0, 0.0, 2.0])
    start = torch.tensor([[0.0, 0.0, -1.0]], dtype=D)
    np.testing.assert_allclose(costs.arc_lengths(pts, start).numpy()[:, 0], [1.0, 5.0, 0.0, 2.0])
    np.testing.assert_allclose(costs.arc_lengths(pts, planar=True).numpy()[:, 0], [5.0, 0.0, 0.0])


def test_obstacle_cost_value():
    scene = Scene([Sphere([0, 0, 0], 1.0)])
    pts = torch.tensor([[2.0, 0, 0], [3.0, 0, 0], [3.0, 0, 0]], dtype=D)[:, None]
    alpha = 2.0
    # backward differences: step t weighs the point it reaches
    expected = math.exp(-alpha * 2.0) * 1.0 + math.exp(-alpha * 2.0) * 0.0
    assert val(costs.obstacle_cost(pts, scene.sdf, alpha)) == pytest.approx(expected)
    start = torch.tensor([[1.5, 0, 0]], dtype=D)
    expected = math.exp(-alpha * 1.0) * 0.5 + expected
    assert val(costs.obstacle_cost(pts, scene.sdf, alpha, start)) == pytest.approx(expected)
    # a radius thickens the points
    thick = costs.obstacle_cost(pts, scene.sdf, alpha, start, radius=0.25)
    assert val(thick) == pytest.approx(expected * math.exp(alpha * 0.25))


def test_obstacle_cost_gradient():
    scene = Scene([Sphere([0.2, 0, 0.1], 0.6), Box([1.5, 0.5, 0], [0.5, 0.4, 1.0])])
    pts = rand(7, 3, 3, seed=4)
    start = torch.tensor(np.random.default_rng(5).normal(size=(3, 3)), dtype=D)
    gradcheck(lambda p: costs.obstacle_cost(p, scene.sdf, 3.0, start), pts)
    gradcheck(lambda p: costs.obstacle_cost(p, scene.sdf, 3.0, None, 0.1), pts)


def test_obstacle_cost_is_safe_where_nothing_moves():
    # a standing person (all steps of length 0): no NaN from the gradient of a norm at 0
    scene = Scene([Sphere([0, 0, 0], 1.0)])
    pts = torch.full((5, 2, 3), 0.5, dtype=D, requires_grad=True)
    c = costs.obstacle_cost(pts, scene.sdf, 5.0, pts.detach()[0])
    c.backward()
    assert val(c) == 0.0 and torch.isfinite(pts.grad).all()


def human_robot_case():
    human = rand(6, 2, 3, seed=6)
    robot = rand(6, 1, 3, seed=7)
    hs = torch.tensor(np.random.default_rng(8).normal(size=(2, 3)), dtype=D)
    rs = torch.tensor(np.random.default_rng(9).normal(size=(1, 3)), dtype=D)
    return human, robot, hs, rs


def test_human_robot_paper_value():
    human = torch.tensor([[0.0, 0, 0], [1.0, 0, 0]], dtype=D)[:, None]
    robot = torch.tensor([[0.0, 3, 0], [0.0, 1, 0]], dtype=D)[:, None]
    # one step (t = 2): exp(-alpha |p_2 - x_2|) * |p_2 - p_1| * |x_2 - x_1|
    expected = math.exp(-0.5 * math.sqrt(2.0)) * 1.0 * 2.0
    c = costs.human_robot_cost(human, robot, alpha=0.5, form='paper')
    assert val(c) == pytest.approx(expected)


def test_human_robot_paper_gradient():
    human, robot, hs, rs = human_robot_case()
    gradcheck(lambda h, r: costs.human_robot_cost(h, r, 1.5, hs, rs, form='paper'), human, robot)
    gradcheck(lambda h, r: costs.human_robot_cost(h, r, 1.5, planar=True, form='paper'), human, robot)


def test_human_robot_paper_ignores_a_standing_agent():
    # The seed's form: a robot standing still right next to the human costs nothing.
    human = torch.tensor([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], dtype=D)[:, None]
    robot = torch.tensor([[0.15, 0.05, 0]] * 3, dtype=D)[:, None]
    assert val(costs.human_robot_cost(human, robot, 1.0, form='paper')) == 0.0
    assert val(costs.human_robot_cost(human, robot, form='margin', margin=0.5)) > 0.0


def test_human_robot_margin_value_and_gradient():
    human = torch.tensor([[0.0, 0, 0], [0.0, 0, 5]], dtype=D)[:, None]
    robot = torch.tensor([[0.3, 0.4, 9], [3.0, 0, 0]], dtype=D)[:, None]
    # planar: step 1 is 0.5 m apart (gap 0.5), step 2 is 3 m (clear)
    c = costs.human_robot_cost(human, robot, form='margin', margin=1.0, planar=True)
    assert val(c) == pytest.approx(0.25)
    human, robot, _, _ = human_robot_case()
    gradcheck(lambda h, r: costs.human_robot_cost(h, r, form='margin', margin=2.5), human, robot)
    with pytest.raises(ValueError, match='positive margin'):
        costs.human_robot_cost(human, robot, form='margin')
    with pytest.raises(ValueError, match='form must be one of'):
        costs.human_robot_cost(human, robot, form='barrier')


def test_smoothness_matrix_as_printed():
    k = costs.smoothness_matrix(7, 'paper').numpy()
    band = [1, -4, 6, -4, 1]
    for i in range(2, 5):
        np.testing.assert_array_equal(k[i, i - 2:i + 3], band)
    np.testing.assert_array_equal(k[0, :3], [6, -4, 1])
    np.testing.assert_array_equal(k[-2, -3:], [-4, 6, -4])
    np.testing.assert_array_equal(k[-1, -3:], [1, -4, 1])  # the printed last row ends with 1
    assert np.allclose(k, k.T)
    # as printed, K is indefinite: x^T K x alone is unbounded below
    assert np.linalg.eigvalsh(k).min() < -1.0


def test_free_end_matrix_is_the_sum_of_squared_accelerations():
    n = 9
    k = costs.smoothness_matrix(n, 'free_end')
    assert np.linalg.eigvalsh(k.numpy()).min() > -1e-12
    x = rand(n, 2, seed=10).detach()
    start = torch.tensor([0.4, -0.3], dtype=D)
    padded = torch.cat((start[None], start[None], x))  # at rest at the start
    acc = padded[2:] - 2 * padded[1:-1] + padded[:-2]
    value = costs.smoothness_cost(x, start, 'free_end')
    assert val(value) == pytest.approx(float((acc ** 2).sum()))
    # it differs from the printed K in the last two rows only
    diff = (k - costs.smoothness_matrix(n, 'paper')).numpy()
    assert np.abs(diff[:-2, :-2]).max() == 0


@pytest.mark.parametrize('variant', ['paper', 'free_end'])
def test_smoothness_cost_value_and_gradient(variant):
    x = rand(8, 3, seed=11)
    start = torch.tensor([0.1, 0.2, 0.3], dtype=D)
    k = costs.smoothness_matrix(8, variant)
    rel = (x - start).detach()
    expected = sum(float(rel[:, c] @ k @ rel[:, c]) for c in range(3))
    assert val(costs.smoothness_cost(x, start, variant)) == pytest.approx(expected)
    gradcheck(lambda y: costs.smoothness_cost(y, start, variant), x)
    # a robot standing where it is costs nothing
    assert val(costs.smoothness_cost(start.expand(8, 3), start, variant)) == 0.0


def test_robot_goal_and_obstacle_costs_through_pinocchio():
    robot = RobotModel.from_urdf(config_path('robot_arm.urdf'), ['ee'])
    scene = Scene([Sphere([0.3, 0.0, 0.5], 0.15)])
    start = torch.tensor(robot.positions(np.zeros(4)), dtype=D)
    x = rand(5, 4, seed=12, scale=0.5)

    def robot_goal(traj):
        return costs.goal_cost(robot.frame_positions(traj)[-1, 0], [0.3, 0.2, 0.4])

    def robot_obstacle(traj):
        return costs.obstacle_cost(robot.frame_positions(traj), scene.sdf, 4.0, start, radius=0.05)

    gradcheck(robot_goal, x)
    gradcheck(robot_obstacle, x)
    p = robot.positions(x.detach().numpy())[-1, 0]
    assert val(robot_goal(x)) == pytest.approx(float(((p - [0.3, 0.2, 0.4]) ** 2).sum()))
