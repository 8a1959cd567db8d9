"""The robot side of the online core (JointPlanner) and the closed-loop crossing,
with the shipped network, real recorded walks (the shipped test-split bags) and
the mobile base through Pinocchio."""

import numpy as np
import pytest
import torch

from hmp_ros.bag_io import read_human_bag
from hmp_ros.evaluation.closed_loop import run_closed_loop
from hmp_ros.kinematics import HumanModel
from hmp_ros.online import OnlinePredictor
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.resources import config_path
from hmp_ros.robot.model import RobotModel
from hmp_ros.robot_plan import MIN_SOLVE_SHARE, JointPlanner, PlannerNotReady
from hmp_ros.sample_bags import shipped_walking_bags
from hmp_ros.scene import Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX

torch.set_num_threads(1)
MODEL = config_path('optimization.yaml').parents[1] / 'models' / 'hmp_default.safetensors'


@pytest.fixture(scope='module')
def recording():
    return read_human_bag(shipped_walking_bags()[0])


def planner_for(recording, config=None, horizon=30):
    human = HumanModel.from_urdf_string(recording.urdf)
    online = OnlinePredictor.from_checkpoint(MODEL, human=human, config=config)
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    return JointPlanner(online, robot, config, horizon=horizon)


def feed(planner, recording, frames):
    for stamp, state in zip(recording.stamps_ns[:frames], recording.states[:frames]):
        planner.online.add(int(stamp), state)
    return int(recording.stamps_ns[frames - 1])


def test_plan_starts_at_the_robot_and_steps_at_the_model_rate(recording):
    planner = planner_for(recording)
    now = feed(planner, recording, 40)
    with pytest.raises(PlannerNotReady, match='no robot goal'):
        planner.plan(now)
    planner.set_goal([3.0, 1.0])
    with pytest.raises(PlannerNotReady, match='no robot state'):
        planner.plan(now)
    q0 = planner.configuration_from_pose([0.5, 1.0, 0.0], 0.3)
    planner.set_state(now, q0)
    plan = planner.plan(now)
    assert plan.q.shape == (31, 3) and plan.stamps_ns.shape == (31,)
    np.testing.assert_array_equal(plan.q[0], q0)
    assert plan.stamps_ns[0] == now
    np.testing.assert_allclose(np.diff(plan.stamps_ns), 1e9 / 30, atol=1)
    assert not plan.stopped and plan.human.last_stamp_ns == now
    # heading for the goal, within the URDF's speed limit (1.5 m/s per axis)
    assert np.linalg.norm(plan.positions[-1, :2] - [3.0, 1.0]) < np.linalg.norm([2.5, 0.0])
    assert np.abs(np.diff(plan.q[:, :2], axis=0)).max() <= 1.5 / 30 * 1.05
    # a stale robot state is not planned from
    with pytest.raises(PlannerNotReady, match='old'):
        planner.plan(now + 10**9)


def test_the_budget_covers_the_whole_plan_and_the_robot_gets_what_is_left(recording):
    """A plan's budget is the cycle's: the network's prediction comes off it, and
    the robot's solve (the plan's last work) gets all that is left, not a share."""
    planner = planner_for(recording)
    now = feed(planner, recording, 40)
    planner.set_goal([3.0, 1.0])
    planner.set_state(now, planner.configuration_from_pose([0.5, 1.0, 0.0], 0.3))
    plan = planner.plan(now, 1.0)
    robot_budget = plan.solver['budget']
    assert robot_budget <= 1.0 - plan.predict_time
    assert robot_budget > 0.5          # the person has no goal: nothing else used it
    # A budget the prediction alone overruns still leaves the solve its floor.
    tight = planner.plan(now, 1e-4)
    assert 0.0 <= tight.solver['budget'] <= MIN_SOLVE_SHARE * 1e-4
    assert planner.plan(now, None).solver['budget'] is None     # the config's: no limit


def test_falls_back_to_a_stopping_plan(recording):
    # The robot starts deep inside an obstacle whose potential overflows: the
    # solve's guard trips and the plan holds the robot where it is.
    config = OptimizationConfig.default().replace(alpha=2000.0)
    planner = planner_for(recording, config)
    now = feed(planner, recording, 40)
    planner.online.set_scene(Scene([Sphere([0.5, 1.0, 0.6], 1.0, name='ball')]))
    q0 = planner.configuration_from_pose([0.5, 1.0], 0.0)
    planner.set_state(now, q0)
    planner.set_goal([4.0, 1.0])
    plan = planner.plan(now)
    assert plan.stopped and 'non-finite' in plan.reason
    np.testing.assert_array_equal(plan.q, np.repeat(q0[None], 31, axis=0))
    assert planner.stops == 1


def test_closed_loop_crossing_is_clear_and_gets_closer(recording):
    human = HumanModel.from_urdf_string(recording.urdf)
    planner = planner_for(recording, horizon=60)
    run = run_closed_loop(recording.stamps_ns, recording.states, human, planner, budget=0.08)
    m = run.metrics
    assert m['plans'] > 20 and m['stops'] == 0
    assert not m['collision'] and m['min_distance'] >= m['safety_distance']
    assert m['final_distance_to_goal'] < 0.5 * m['start_distance_to_goal']
    # The straight line would have hit the person: the crossing is a real one.
    line = run.start + np.linspace(0, 1, 50)[:, None] * (run.goal - run.start)
    gaps = np.linalg.norm(run.truth_points[:, :, None, :2] - line[None, None], axis=-1)
    assert gaps.min() < 0.1


def test_an_arm_plans_its_end_effector_towards_the_goal(recording):
    human = HumanModel.from_urdf_string(recording.urdf)
    online = OnlinePredictor.from_checkpoint(MODEL, human=human)
    arm = RobotModel.from_urdf(config_path('robot_arm.urdf'), ['ee'])
    # An arm beside the person: 3-D distances between the person and the hand.
    config = OptimizationConfig.default()
    config = config.replace(human_robot=config.human_robot.__class__(
        **{**config.human_robot.__dict__, 'planar': False}))
    planner = JointPlanner(online, arm, config, horizon=30, frame='ee')
    assert not planner.planar
    with pytest.raises(ValueError, match='not the planar base'):
        planner.configuration_from_pose([0, 0], 0.0)
    now = feed(planner, recording, 40)
    q0 = np.zeros(arm.nq)
    planner.set_state(now, q0)
    goal = arm.positions(q0)[0] + np.array([0.25, 0.2, -0.3])   # within the arm's reach
    planner.set_goal(goal)
    plan = planner.plan(now)
    assert plan.q.shape == (31, arm.nq) and not plan.stopped
    start_error = np.linalg.norm(arm.positions(q0)[0] - goal)
    assert plan.goal_error < 0.25 * start_error
    np.testing.assert_allclose(plan.positions[-1], arm.positions(plan.q[-1])[0])


def test_no_progress_within_the_budget_gives_the_network_and_a_stopping_plan(recording):
    """A budget that ends before any step lowers the cost is a failure, not a plan:
    the person is the network's own prediction and the robot stays where it is."""
    config = OptimizationConfig.default().with_solver(method='lbfgs', wall_time=1e-6)
    planner = planner_for(recording, config)
    now = feed(planner, recording, 40)
    online = planner.online
    online.optimise = True
    online.set_goal(online.human.key_points(recording.states[70:71])[0, 2])    # right wrist
    prediction = online.step(now)
    assert prediction.fell_back and not prediction.optimised
    assert prediction.reason.startswith('no progress within the budget')
    np.testing.assert_allclose(prediction.states_urdf, prediction.network_states_urdf)
    assert prediction.solver['no_progress']

    planner.set_goal([3.0, 1.0])
    q0 = planner.configuration_from_pose([0.5, 1.0, 0.0], 0.3)
    planner.set_state(now, q0)
    plan = planner.plan(now)
    assert plan.stopped and 'no progress' in plan.reason
    np.testing.assert_array_equal(plan.q, np.repeat(q0[None], len(plan.q), 0))
    # With a budget it can work in, the same cycle plans.
    good = planner_for(recording)
    good.set_goal([3.0, 1.0])
    good.set_state(feed(good, recording, 40), q0)
    assert not good.plan(now).stopped


def _reaching_planner(recording, config=None):
    """A planner whose person has a hand goal (optimise on) and whose robot crosses."""
    planner = planner_for(recording, config, horizon=30)
    now = feed(planner, recording, 40)
    online = planner.online
    online.optimise = True
    online.set_goal(online.human.key_points(recording.states[69:70])[0, 2])   # right wrist, 1 s on
    planner.set_goal([3.0, 1.0])
    planner.set_state(now, planner.configuration_from_pose([0.5, 1.0, 0.0], 0.3))
    return planner, now


def test_the_person_is_handed_out_before_the_robot_is_solved(recording):
    planner, now = _reaching_planner(recording)
    handed = []
    plan = planner.plan(now, on_human=lambda human, late: handed.append((planner.plans, human,
                                                                          late)))
    assert len(handed) == 1
    plans_then, human, late = handed[0]
    assert late == []
    assert plans_then == 0 and planner.plans == 1       # before the robot's plan existed
    assert human is plan.human and human.optimised and not plan.stopped
    # the person's own solve bent the prediction to the goal
    network_points = planner.online.human.key_points(human.network_states_urdf)
    goal = planner.online.goal()
    assert human.goal_error < 0.5 * np.linalg.norm(network_points[-1, 2] - goal)


def test_person_first_reaches_what_the_joint_block_solve_converges_to(recording):
    """With the default share (0: the robot yields) the person's solve does not
    depend on the robot, so solving the person first and then the robot lands
    where the block rounds converge (here: a share of 1e-9, the joint path)."""
    first, now = _reaching_planner(recording)
    config = OptimizationConfig.default()
    config = config.replace(human_robot=config.human_robot.__class__(
        **{**config.human_robot.__dict__, 'human_share': 1e-9}))
    joint, _ = _reaching_planner(recording, config)
    a, b = first.plan(now), joint.plan(now)
    assert not a.stopped and not b.stopped
    np.testing.assert_allclose(a.q, b.q, atol=0.02)
    # Two solves of nearly the same problem, each to its tolerance: they agree to
    # a few centimetres along the way (the network's curvature; 2 cm seen) and at
    # the goal, which is what the person-first rule is about, to millimetres.
    np.testing.assert_allclose(a.human.key_points, b.human.key_points, atol=0.03)
    assert abs(a.human.goal_error - b.human.goal_error) < 0.005


def _planner_owing_two_frames(recording, late_answer_mode):
    """A planner 50 frames in, a robot goal and state, and the two frames it owes
    since frame 40 at 10 Hz: (planner, now, late stamps)."""
    planner = planner_for(recording, horizon=60)
    planner.online.late_answer_mode = late_answer_mode
    now = feed(planner, recording, 50)
    planner.set_goal([3.0, 1.0])
    planner.set_state(now, planner.configuration_from_pose([0.5, 1.0, 0.0], 0.3))
    late = planner.online.late_stamps(int(recording.stamps_ns[40]), int(1e9 / 10))
    assert len(late) == 2
    return planner, now, late


def test_late_frames_share_the_plans_network_pass(recording):
    """Frames of missed cycles handed to plan() come back with the person's
    prediction, equal to the predictor's own batched answer for them."""
    planner, now, late = _planner_owing_two_frames(recording, 'own_history')
    handed = []
    planner.plan(now, on_human=lambda human, late: handed.append(late), late_stamps=late)
    got = handed[0]
    expected = planner.online.predict_many(late)
    assert [p.last_stamp_ns for p in got] == late
    for a, b in zip(got, expected):
        assert a.horizon == planner.online.horizon
        np.testing.assert_array_equal(a.stamps_ns, b.stamps_ns)
        np.testing.assert_allclose(a.states_urdf, b.states_urdf, atol=1e-5)
        np.testing.assert_allclose(a.key_points, b.key_points, atol=1e-5)


def test_late_frames_are_continued_from_the_plans_person_prediction(recording):
    """late_answer_mode 'continued' (the default): frames of missed cycles come back
    with the person's prediction, each the part of it in its own (online) horizon."""
    planner, now, late = _planner_owing_two_frames(recording, 'continued')
    handed = []
    planner.plan(now, on_human=lambda human, late: handed.append((human, late)), late_stamps=late)
    human, got = handed[0]
    assert [p.last_stamp_ns for p in got] == late
    frame_ns = planner.online.frame_ns
    for answer in got:
        keep = planner.online.horizon - round((human.last_stamp_ns - answer.last_stamp_ns) / frame_ns)
        assert answer.continued_from_ns == human.last_stamp_ns and answer.horizon == keep < 30
        np.testing.assert_array_equal(answer.stamps_ns, human.stamps_ns[:keep])
        np.testing.assert_array_equal(answer.states_urdf, human.states_urdf[:keep])


def test_late_frames_that_carry_a_delta_share_the_plans_pass(recording):
    """With the person optimised toward a goal, late frames carry the newest
    solve's delta; a plan tick answers them in its own decoder pass, as
    predict_many would (with the delta, and the plain network beside it)."""
    human = HumanModel.from_urdf_string(recording.urdf)
    online = OnlinePredictor.from_checkpoint(MODEL, human=human, optimise=True,
                                             late_answer_mode='own_history')
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    planner = JointPlanner(online, robot, horizon=60)
    feed(planner, recording, 40)
    plain = online.step()
    online.set_goal(plain.key_points[-1, KEY_POINT_INDEX['rWrist']] + np.array([0.2, 0.0, 0.1]))
    assert online.step().optimised
    for stamp, state in zip(recording.stamps_ns[40:46], recording.states[40:46]):
        online.add(int(stamp), state)
    now = int(recording.stamps_ns[45])
    planner.set_goal([3.0, 1.0])
    planner.set_state(now, planner.configuration_from_pose([0.5, 1.0, 0.0], 0.3))
    late = online.late_stamps(online.last_stamp() - 4 * round(1e9 / 30), round(1e9 / 30))
    assert len(late) == 3 and all(d is not None for d in
                                  online.late_deltas([('default', s) for s in late]))
    expected = online.predict_many(late)           # before the plan's solve moves the warm start
    handed = []
    planner.plan(now, on_human=lambda human, late: handed.append(late), late_stamps=late)
    got = handed[0]
    assert [p.last_stamp_ns for p in got] == late
    for a, b in zip(got, expected):
        assert a.reason == b.reason and a.reason.startswith('the newest solve')
        np.testing.assert_allclose(a.states_urdf, b.states_urdf, atol=1e-5)
        np.testing.assert_allclose(a.network_states_urdf, b.network_states_urdf, atol=1e-5)
        assert np.abs(a.states_urdf - a.network_states_urdf).max() > 1e-4
