"""Experiment cores on real rollouts: goal reaching, obstacle avoidance and the
joint human-robot crossing (with and without the joint objective)."""

import numpy as np
import pytest
import torch

from hmp_ros.optim import HumanTask, MotionProblem, OptimizationConfig, RobotTask
from hmp_ros.optim.experiments import (collision_fraction, crossing_metrics, crossing_robot_task,
                                       interpolation_baseline,
                                       optimize_goal, optimize_goal_obstacle, path_length,
                                       plan_crossing)
from hmp_ros.resources import config_path
from hmp_ros.robot import RobotModel
from hmp_ros.scene import Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX

torch.set_num_threads(1)
WRIST = KEY_POINT_INDEX['rWrist']
PELVIS = KEY_POINT_INDEX['pelvis']
# The scenarios here move the robot faster than its URDF limits: the earlier
# weights (no speed or velocity terms, lambda_6 = 1).
# weights (no speed or velocity terms, lambda_6 = 1), and the paper's plain
# c_c = ||delta||^2 (the toy network reaches its goals only through the base).
CONFIG = OptimizationConfig().with_weights(robot_speed=0.0, robot_velocity=0.0, robot_smoothness=1.0
                                          ).replace(base_position_control=1.0)
D = torch.float64


def unoptimised(roll, key_points, horizon, dtype=D):
    with torch.no_grad():
        return key_points(roll(torch.zeros(horizon, 66, dtype=dtype)))


@pytest.mark.parametrize('horizon', [15, 30])
def test_optimize_goal_reaches_the_hand_goal(standing_gru, key_points, horizon):
    roll, hist = standing_gru
    base = unoptimised(roll, key_points, horizon)
    goal = (base[-1, WRIST] + torch.tensor([0.15, -0.2, 0.4], dtype=D)).numpy()
    states, result = optimize_goal(roll, key_points, goal, WRIST, horizon, CONFIG,
                                   current_state=hist[-1], dtype=D)
    assert states.shape == (horizon, 66) and not result.fell_back
    wrist = key_points(states)[:, WRIST]
    assert float((wrist[-1] - torch.tensor(goal)).norm()) < 0.01
    assert float((base[-1, WRIST] - torch.tensor(goal)).norm()) > 0.4


def test_interpolation_baseline():
    path = interpolation_baseline(np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.0, 1.6]), 3)
    np.testing.assert_allclose(path, [[0.1, 0, 1.2], [0.2, 0, 1.4], [0.3, 0, 1.6]])
    t = interpolation_baseline(torch.zeros(3), torch.ones(3), 4)
    assert torch.is_tensor(t) and t.shape == (4, 3)
    torch.testing.assert_close(t[-1], torch.ones(3))


def test_obstacle_objective_keeps_key_points_out(walking_gru, key_points):
    roll, hist = walking_gru
    horizon = 45
    base = unoptimised(roll, key_points, horizon)
    goal = base[-1, PELVIS].numpy()
    # a ball on the predicted path, a little to the side
    mid = base[horizon // 2, PELVIS].numpy()
    scene = Scene([Sphere(mid + [0.0, 0.1, -0.2], 0.3, name='chair')])
    g_states, g_result = optimize_goal(roll, key_points, goal, PELVIS, horizon, CONFIG, dtype=D)
    o_states, o_result = optimize_goal_obstacle(roll, key_points, goal, PELVIS, scene, horizon,
                                                CONFIG, current_state=hist[-1], dtype=D)
    inside_g = collision_fraction(key_points(g_states), scene)
    inside_o = collision_fraction(key_points(o_states), scene)
    assert inside_g > 0.02 and inside_o <= 0.5 * inside_g
    assert 'obstacle' in o_result.terms and not o_result.fell_back
    assert float((key_points(o_states)[-1, PELVIS] - torch.tensor(goal)).norm()) < 0.05


@pytest.fixture(scope='module')
def crossing(key_points, walker_crossing):
    """The walker of ``walker_crossing`` planned with and without the joint objective."""
    c = walker_crossing
    runs = {joint: plan_crossing(c['roll'], key_points, c['human_goal'], c['robot'],
                                 c['robot_start'], c['robot_goal'], c['horizon'],
                                 OptimizationConfig(), joint=joint, current_state=c['s0'])
            for joint in (False, True)}
    return runs, c['robot'], c['robot_start'], c['robot_goal'], c['human_goal']


def test_crossing_without_joint_objective_collides(crossing):
    runs = crossing[0]
    plain = runs[False]
    assert plain['collision'] and plain['min_distance'] < 0
    assert 'human_robot' not in plain['result'].terms
    # each agent goes straight for its goal
    assert plain['robot_path_increase'] == pytest.approx(0.0, abs=0.01)
    assert plain['human_goal_error'] < 0.05 and plain['robot_goal_error'] < 0.05


def test_crossing_with_joint_objective_is_clear_and_reaches_the_goals(crossing):
    runs, robot, robot_start, robot_goal, human_goal = crossing
    joint = runs[True]
    assert not joint['result'].fell_back
    assert not joint['collision'] and joint['min_distance'] >= CONFIG.safety_distance
    assert joint['human_goal_error'] < 0.2 and joint['robot_goal_error'] < 0.2
    # a detour, but a bounded one; the (speed-limited) robot takes most of it
    assert 0 <= joint['human_path_increase'] + joint['robot_path_increase'] < 2.5
    assert joint['robot_path_increase'] > joint['human_path_increase']
    assert joint['robot_trajectory'].shape == (120, 3) and joint['human_states'].shape == (120, 66)
    # the metrics are those of the returned trajectories
    again = crossing_metrics(joint['human_points'], joint['robot_points'], human_goal, robot_goal,
                             0.3, robot.positions(robot_start)[0], CONFIG)
    assert again['min_distance'] == pytest.approx(joint['min_distance'])
    assert again['robot_path_increase'] == pytest.approx(joint['robot_path_increase'])


def test_crossing_robot_task_meets_the_human_midway():
    path = np.stack([np.linspace(0.04, 4.8, 120), np.zeros(120)], axis=1)
    start, goal = crossing_robot_task(path, 120, length=3.0)
    np.testing.assert_allclose(np.linalg.norm(goal - start), 3.0)
    meet = start + 60 / 120 * (goal - start)
    np.testing.assert_allclose(meet, path[59], atol=1e-12)
    assert abs(np.dot(goal - start, path[-1] - path[0])) < 1e-9  # perpendicular


def test_path_length():
    pts = np.array([[1.0, 0, 5], [1.0, 2, 0]])
    assert path_length(pts) == pytest.approx(2.0)  # x-y only
    assert path_length(pts, start=np.array([0.0, 0.0, 0.0])) == pytest.approx(3.0)


def test_robot_only_problem_rolls_the_human_out_once(standing_gru, key_points):
    roll, _ = standing_gru
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    task = RobotTask(robot, [0.0, -2.0, 0.0], goal=[0.0, 2.0])
    human = HumanTask(roll, key_points, 20)
    problem = MotionProblem(CONFIG, human, task, optimize_human=False, dtype=D)
    roll.calls = 0
    result = problem.solve()
    assert roll.calls == 1 and set(result.variables) == {'x'}
    assert result.evaluations > 3 and not result.fell_back
    # the straight line through the standing person is bent around them
    clearance = crossing_metrics(result.aux['key_points'], result.aux['robot_points'], [0, 0],
                                 [0.0, 2.0], task.radius, task.start_position(), CONFIG)
    assert clearance['min_distance'] > CONFIG.safety_distance
    assert clearance['robot_goal_error'] < 0.05


def test_bad_task_inputs(standing_gru, key_points):
    roll, _ = standing_gru
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    with pytest.raises(ValueError, match='horizon must be a positive integer'):
        HumanTask(roll, key_points, 0)
    with pytest.raises(ValueError, match='nq=3'):
        RobotTask(robot, [0.0, 0.0])
    with pytest.raises(ValueError, match='not tracked'):
        RobotTask(robot, [0.0, 0.0, 0.0], frame='base_footprint')
    problem = MotionProblem(CONFIG, HumanTask(roll, key_points, 10, goal=[0, 0, 1]), dtype=D)
    with pytest.raises(ValueError, match='initial delta has shape'):
        problem.solve({'delta': torch.zeros(5, 66, dtype=D)})


def test_robot_obstacle_term_clears_the_robot_body_by_fcl(standing_gru, key_points):
    roll, _ = standing_gru
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'))
    scene = Scene([Sphere([4.0, 0.1, 0.6], 0.4, name='bin')])
    task = RobotTask(robot, [2.0, 0.0, 0.0], goal=[6.0, 0.0])  # straight through the bin
    human = HumanTask(roll, key_points, 40)  # far away; only fixes the horizon here
    problem = MotionProblem(CONFIG, human, task, scene=scene, optimize_human=False, dtype=D)
    straight = problem.initial()['x'].numpy()
    assert robot.trajectory_clearance(straight, scene).min() < 0
    result = problem.solve()
    assert 'robot_obstacle' in result.terms and not result.fell_back
    x = result.variables['x'].numpy()
    assert robot.trajectory_clearance(x, scene).min() > 0  # exact cylinder-sphere distance
    np.testing.assert_allclose(robot.positions(x[-1])[0, :2], [6.0, 0.0], atol=0.05)


def test_guard_keeps_a_given_previous_robot_plan(standing_gru, key_points):
    roll, _ = standing_gru
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'))
    scene = Scene([Sphere([2.0, 0.0, 0.6], 1.0, name='ball')])  # the robot starts inside it
    task = RobotTask(robot, [2.0, 0.0, 0.0], goal=[5.0, 0.0])
    cfg = CONFIG.replace(alpha=500.0)  # exp(-alpha SDF) overflows float32 in there
    problem = MotionProblem(cfg, HumanTask(roll, key_points, 10), task, scene=scene,
                            optimize_human=False, dtype=torch.float32)
    previous = torch.tensor([[2.0, -0.1 * t, 0.0] for t in range(1, 11)])
    result = problem.solve(fallback={'x': previous})
    assert result.fell_back and 'non-finite' in result.reason
    assert torch.equal(result.variables['x'], previous)
    with pytest.raises(ValueError, match='fallback x has shape'):
        problem.solve(fallback={'x': previous[:3]})


def test_the_limb_weighting_needs_a_person_standing_and_a_goal_in_reach(standing_gru, key_points):
    """MotionProblem weights c_c off the wrist's limb only where the task says
    the person stands (base_travel) and the goal is within reach of the base now."""
    roll, _ = standing_gru
    cfg = OptimizationConfig().replace(off_limb_control=1000.0)
    start = np.zeros((9, 3))
    start[KEY_POINT_INDEX['pelvis']] = [1.0, 2.0, 0.9]

    def weights(travel, goal):
        task = HumanTask(roll, key_points, 10, goal=goal, goal_index=KEY_POINT_INDEX['rWrist'],
                         start_points=start, base_travel=travel)
        return MotionProblem(cfg, task, dtype=D).control_weights

    near, far = [1.3, 2.2, 1.6], [2.5, 2.0, 1.2]
    assert float(weights(0.0, near).max()) == cfg.off_limb_control
    assert weights(0.0, far) is None            # 1.5 m away: the body has to go there
    assert weights(0.8, near) is None           # walking
    assert weights(None, near) is None          # travel unknown: the paper's term
