"""The Gauss-Newton / Levenberg-Marquardt solver against the L-BFGS reference,
on real problems: GRU rollouts, the shipped network, the human kinematics,
the mobile base through Pinocchio."""

import numpy as np
import pytest
import torch

from hmp_ros.model.history_start import NETWORK_START
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.optim import HumanTask, MotionProblem, OptimizationConfig
from hmp_ros.optim.experiments import optimize_goal_obstacle, plan_crossing
from hmp_ros.optim import gauss_newton as gn
from hmp_ros.optim.gauss_newton import knot_basis
from hmp_ros.optim.rollouts import ConstantVelocityRollout
from hmp_ros.resources import config_path
from hmp_ros.scene import Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX

torch.set_num_threads(1)
WRIST = KEY_POINT_INDEX['rWrist']
PELVIS = KEY_POINT_INDEX['pelvis']
# The paper's plain c_c = ||delta||^2 on these problems: the toy networks barely
# react to a joint's delta, and goals half a metre off are only reached through
# the base; the weighted c_c of the shipped configuration has its own test below.
PAPER = OptimizationConfig().replace(base_position_control=1.0)
GN = PAPER.with_solver(method='gauss_newton', max_iterations=20)
LBFGS = PAPER.with_solver(method='lbfgs')


def wrist_goal(roll, key_points, horizon, offset=(0.1, -0.2, 0.35)):
    with torch.no_grad():
        p = key_points(roll(torch.zeros(horizon, 66, dtype=torch.float64)))
    return (p[-1, WRIST] + torch.tensor(offset, dtype=torch.float64)).numpy()


def solve(roll, key_points, horizon, goal, config, batched=False, dtype=torch.float64):
    task = HumanTask(roll, key_points, horizon, goal=goal, goal_index=WRIST, batched=batched)
    return MotionProblem(config, task, dtype=dtype).solve()


def test_reaches_the_reference_optimum_in_far_fewer_rollouts(standing_gru, key_points):
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 20)
    reference = solve(roll, key_points, 20, goal, LBFGS)
    # Linearisations and their trial rollouts only (a secant step is one more rollout).
    result = solve(roll, key_points, 20, goal, GN.with_solver(secant_steps=0))
    assert not result.fell_back and result.status == 'converged'
    assert result.cost_final <= 1.02 * reference.cost_final
    assert result.evaluations * 2 <= reference.evaluations
    wrist = key_points(result.aux['states'])[-1, WRIST]
    assert float((wrist - torch.tensor(goal)).norm()) < 0.005
    # the returned states are the rollout of the returned delta
    with torch.no_grad():
        again = roll(result.variables['delta'])
    torch.testing.assert_close(result.aux['states'], again)


@pytest.fixture(scope='module')
def shipped():
    # The network's own start: these tests hold the solver's steps to thresholds
    # on this problem (a gliding statue, which the history start would feed the
    # network's large one-step miss back into); hmp bench measures the default.
    return MotionPredictor.from_checkpoint(config_path('optimization.yaml').parents[1]
                                           / 'models' / 'hmp_default.safetensors',
                                           start=NETWORK_START)


def walking_goal(shipped, make_history, key_points, offset):
    """The shipped network on a walking history; a wrist goal ``offset`` from its
    own prediction's end; float32 key points."""
    roll = shipped.prepare(make_history(30, speed=0.03))
    kp = lambda s: key_points(s.double()).float()  # noqa: E731
    with torch.no_grad():
        goal = (kp(roll.predict(30))[-1, WRIST] + torch.tensor(offset)).numpy()
    return roll, kp, goal


def test_batched_rollout_gives_the_same_linearisation(shipped, make_history, key_points):
    # The Jacobian rows from one batched pass equal those of a rollout per row;
    # the batched solve also tries several shares of each step in one pass.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.0, -0.15, 0.25])
    cfg = GN.with_solver(max_iterations=3, secant_steps=0)
    delta = torch.full((30, 66), 2e-4)
    found = {}
    for batched in (True, False):
        task = HumanTask(roll, kp, 30, goal=goal, goal_index=WRIST, batched=batched)
        problem = MotionProblem(cfg, task, dtype=torch.float32)
        layout = gn._Layout(problem, None, tuple(range(66)))
        found[batched] = gn._linearise(problem, layout, delta, None)
    torch.testing.assert_close(found[True].grad, found[False].grad, rtol=1e-3, atol=1e-3)
    torch.testing.assert_close(found[True].rows, found[False].rows, rtol=1e-3, atol=1e-3)
    assert found[True].cost == pytest.approx(found[False].cost, rel=1e-5)
    assert float(found[True].rows.abs().max()) > 1.0
    batched = solve(roll, kp, 30, goal, cfg, batched=True, dtype=torch.float32)
    rows = solve(roll, kp, 30, goal, cfg, batched=False, dtype=torch.float32)
    assert batched.cost_final < 0.05 * batched.cost_initial
    assert rows.cost_final < 0.05 * rows.cost_initial


@pytest.mark.parametrize('base_position_control', [1.0, 1000.0])
def test_goal_only_linearisation_equals_the_full_one(shipped, make_history, key_points,
                                                     base_position_control):
    # A goal-only problem's linearisation skips the cost's own batch row and the
    # backward pass through every step's kinematics: its gradient, formed from
    # the goal rows, must be the exact gradient of the full path (autograd
    # through the whole cost), its rows and cost the same.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.2, 0.2])
    cfg = GN.replace(base_position_control=base_position_control)
    task = HumanTask(roll, kp, 30, goal=goal, goal_index=WRIST, batched=True)
    problem = MotionProblem(cfg, task, dtype=torch.float32)
    layout = gn._solve_layout(problem, cfg.solver)
    z = layout.z_from_delta(torch.as_tensor(
        np.random.default_rng(1).standard_normal((30, 66)) * 3e-4, dtype=torch.float32))
    full = gn._linearise(problem, layout, z, None)
    fast = gn._linearise(problem, layout, z, None, gn._Prior(layout, problem))
    assert fast.cost == pytest.approx(full.cost, rel=1e-5)
    torch.testing.assert_close(fast.rows, full.rows, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(fast.grad, full.grad, rtol=1e-3, atol=1e-3 * float(full.grad.abs().max()))
    assert float(full.grad.abs().max()) > 1.0


def test_secant_steps_lower_the_cost_for_a_rollout_each(shipped, make_history, key_points):
    # One linearisation (a backward pass) each; the secant steps then cost one
    # plain rollout apiece and must bring the cost further down.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.1, -0.25, 0.3])
    plain = solve(roll, kp, 30, goal, GN.with_solver(max_iterations=1, max_evaluations=2),
                  batched=True, dtype=torch.float32)
    secant = solve(roll, kp, 30, goal, GN.with_solver(max_iterations=1, max_evaluations=4,
                                                      secant_steps=2),
                   batched=True, dtype=torch.float32)
    assert plain.iterations == secant.iterations == 1
    assert plain.evaluations == 2 and secant.evaluations > 2
    assert secant.cost_final < 0.7 * plain.cost_final, (plain.cost_final, secant.cost_final)
    # what is returned is the rollout of what is returned
    with torch.no_grad():
        again = roll(secant.variables['delta'].float())
    torch.testing.assert_close(secant.aux['states'].float(), again, rtol=1e-4, atol=1e-5)


class CountingRollout:
    """A batched rollout that counts the passes autograd will differentiate."""

    def __init__(self, roll):
        self.roll, self.backward_passes, self.passes = roll, 0, 0

    def __call__(self, delta):
        self.passes += 1
        self.backward_passes += int(torch.is_grad_enabled() and delta.requires_grad)
        return self.roll(delta)


def test_carried_goal_rows_replace_the_backward_pass(shipped, make_history, key_points):
    # Cycle 1 linearises; cycle 2 (the goal moved 2 cm) starts from cycle 1's goal
    # rows: no backward pass, one rollout for the start point, and the cost falls.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.1, 0.15])
    cfg = GN.with_solver(max_iterations=1, max_evaluations=2, secant_steps=0)
    first = solve(roll, kp, 30, goal, cfg, batched=True, dtype=torch.float32)
    assert first.goal_rows is not None and first.goal_rows.shape == (3, 30 * 66)

    def second(rows, config):
        counting = CountingRollout(roll)
        task = HumanTask(counting, kp, 30, goal=goal + np.array([0.02, 0.0, 0.0]),
                         goal_index=WRIST, batched=True)
        result = MotionProblem(config, task, dtype=torch.float32).solve(
            first.variables, goal_rows=rows)
        return result, counting

    carried, counting = second(first.goal_rows, cfg)
    assert counting.backward_passes == 0 and carried.iterations == 1
    assert carried.linearisations == 0 and first.linearisations == 1
    assert carried.goal_rows is not None
    # Off, or with rows that point the wrong way: a linearisation (a backward pass).
    exact, counting = second(first.goal_rows, cfg.with_solver(carried_cycles=0))
    assert counting.backward_passes == 1
    # The carried step lowers the cost by most of what the exact step does.
    gain = lambda r: r.cost_initial - r.cost_final  # noqa: E731
    assert gain(carried) > 0.7 * gain(exact) > 0, (carried.cost_final, exact.cost_final)
    unprobed = cfg.with_solver(carried_probes=0)
    wrong, counting = second(-first.goal_rows, unprobed.with_solver(max_evaluations=4))
    assert counting.backward_passes == 1 and wrong.iterations == 1
    assert wrong.linearisations == 1
    assert wrong.cost_final < wrong.cost_initial
    # The probes (on by default) measure the goal point's change along the rows'
    # span in the start point's pass, so even rows pointing the wrong way are put
    # right there: no backward pass, and the cost falls as with the true rows.
    probed, counting = second(-first.goal_rows, cfg.with_solver(max_evaluations=4))
    assert counting.backward_passes == 0 and counting.passes == 2
    assert probed.linearisations == 0
    assert gain(probed) > 0.7 * gain(exact), (probed.cost_final, exact.cost_final)
    # A budget below solver.carried_probes_min_budget: no probes, so a linearisation.
    _, counting = second(-first.goal_rows, cfg.with_solver(max_evaluations=4, wall_time=10.0,
                                                           carried_probes_min_budget=20.0,
                                                           exact_min_budget=None))
    assert counting.backward_passes == 1
    # A budget that holds an exact linearisation (solver.exact_min_budget): the
    # true rows are not used, the solve linearises; below it they are carried.
    roomy = cfg.with_solver(wall_time=10.0, exact_min_budget=5.0, carried_probes=0)
    exact, counting = second(first.goal_rows, roomy)
    assert counting.backward_passes == 1 and exact.linearisations == 1
    assert not roomy.solver.carries_goal_rows()
    tight = roomy.with_solver(exact_min_budget=20.0)
    carried_again, counting = second(first.goal_rows, tight)
    assert counting.backward_passes == 0 and carried_again.linearisations == 0
    assert tight.solver.carries_goal_rows()


def test_carried_rows_are_read_in_the_weights_of_the_solve_reading_them(
        shipped, make_history, key_points):
    # Rows handed on are in delta's units; a solve whose channel weights differ from
    # those they were made under (off_limb_control follows a gate) takes them into its
    # own variables: exact rows at the start point then give the exact step.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.1, 0.15])
    cfg = GN.with_solver(max_iterations=1, max_evaluations=2, secant_steps=0,
                         carried_probes=0, trial_steps=5, carried_trial_steps=5)
    weighted = cfg.replace(base_position_control=1000.0)
    task = HumanTask(roll, kp, 30, goal=goal, goal_index=WRIST, batched=True)
    start = {'delta': torch.full((30, 66), 1e-3)}
    rows = gn.goal_rows_at(MotionProblem(cfg, task, dtype=torch.float32), start['delta'],
                           cfg.solver)      # made under weights 1
    problem = MotionProblem(weighted, task, dtype=torch.float32)
    carried = problem.solve(start, goal_rows=rows)
    exact = problem.solve(start, goal_rows=None)
    assert carried.linearisations == 0 and exact.linearisations == 1
    assert carried.cost_final < carried.cost_initial
    torch.testing.assert_close(carried.variables['delta'], exact.variables['delta'],
                               rtol=1e-3, atol=1e-6)


def test_the_first_pass_also_gives_the_network_prediction(shipped, make_history, key_points):
    # A warm start (delta != 0) without the network's own prediction: the solver
    # computes it as one more row of its first batched pass.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.0, -0.1, 0.2])
    task = HumanTask(roll, kp, 30, goal=goal, goal_index=WRIST, batched=True)
    warm = {'delta': torch.full((30, 66), 1e-3)}
    MotionProblem(GN.with_solver(max_iterations=1), task, dtype=torch.float32).solve(warm)
    assert task.reference_states is not None
    torch.testing.assert_close(task.reference_states, roll.predict(30), rtol=1e-4, atol=1e-5)


def test_knots_give_a_piecewise_linear_delta_that_still_reaches_the_goal(standing_gru, key_points):
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 21)
    result = solve(roll, key_points, 21, goal, GN.with_solver(delta_knots=5))
    delta = result.variables['delta']
    second = delta[2:] - 2 * delta[1:-1] + delta[:-2]
    kinks = {5, 10, 15}  # knots at steps 0, 5, 10, 15, 20; the second difference at t is row t - 1
    for t in range(1, 20):
        if t not in kinks:
            assert float(second[t - 1].abs().max()) < 1e-9
    assert float(second.abs().max()) > 1e-6
    wrist = key_points(result.aux['states'])[-1, WRIST]
    assert float((wrist - torch.tensor(goal)).norm()) < 0.01


def test_knot_basis_interpolates():
    b = knot_basis(9, 3)
    assert b.shape == (9, 3)
    torch.testing.assert_close(b.sum(1), torch.ones(9, dtype=torch.float64))
    torch.testing.assert_close(b[4], torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    assert knot_basis(9, 0) is None and knot_basis(9, 9) is None
    with pytest.raises(ValueError):
        knot_basis(9, 1)


def test_time_budget_returns_an_evaluated_point(standing_gru, key_points):
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 20)
    result = solve(roll, key_points, 20, goal, GN.with_solver(wall_time=1e-6))
    assert result.status == 'time_budget' and not result.fell_back
    # at least one step was taken (a solve always gets one linearisation and one trial)
    assert result.iterations >= 1 and result.cost_final < result.cost_initial
    task = HumanTask(roll, key_points, 20, goal=goal, goal_index=WRIST)
    again = MotionProblem(GN, task, dtype=torch.float64).evaluate(result.variables)
    assert float(again.total) == pytest.approx(result.cost_final)


def test_non_finite_cost_falls_back(key_points):
    s0 = np.zeros(66)
    s0[2] = 0.8
    roll = ConstantVelocityRollout(s0, dtype=torch.float32)
    scene = Scene([Sphere([0.0, 0.0, 0.8], 0.6, name='ball')])   # the person stands inside
    cfg = GN.replace(alpha=400.0)                                   # exp overflows float32
    states, result = optimize_goal_obstacle(roll, key_points, np.array([1.0, 0.0, 0.8]), PELVIS,
                                            scene, 10, cfg, dtype=torch.float32)
    assert result.fell_back and 'non-finite' in result.reason
    assert torch.equal(result.variables['delta'], torch.zeros(10, 66))


def test_crossing_robot_yields_more_than_the_human(key_points, walker_crossing):
    c = walker_crossing
    runs = {}
    for name, cfg in (('gn', OptimizationConfig.default()), ('lbfgs', OptimizationConfig.default()
                                                              .with_solver(method='lbfgs'))):
        runs[name] = plan_crossing(c['roll'], key_points, c['human_goal'], c['robot'],
                                   c['robot_start'], c['robot_goal'], c['horizon'], cfg,
                                   current_state=c['s0'])
    gn = runs['gn']
    assert not gn['collision'] and not gn['result'].fell_back
    assert gn['robot_path_increase'] > gn['human_path_increase']
    assert gn['robot_goal_error'] < 0.05 and gn['human_goal_error'] < 0.05
    # L-BFGS on the same cost leaves the robot on its line and moves the person
    # (a cheaper optimum here: the person's delta has the leverage of a whole
    # walk); the block solve's robot-first rule is what makes the robot yield.
    ref = runs['lbfgs']
    assert not ref['collision'] and ref['robot_path_increase'] < gn['robot_path_increase']


def test_goal_rows_at_are_the_goal_points_jacobian(shipped, make_history, key_points):
    # The preparation phase's rows: d(goal point)/d(delta), in delta's own units
    # whatever the channel weights (the solver's z scales the base-position channels
    # by sqrt(base_position_control), here 1000), scaled as the goal residual,
    # checked against central differences along random directions.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.1, 0.15])
    task = HumanTask(roll, kp, 30, goal=goal, goal_index=WRIST, batched=True)
    weighted_gn = OptimizationConfig().with_solver(method='gauss_newton', max_iterations=20
                                                  ).replace(base_position_control=1000.0)
    problem = MotionProblem(weighted_gn, task, dtype=torch.float32)
    delta = torch.full((30, 66), 1e-3)
    rows = gn.goal_rows_at(problem, delta, weighted_gn.solver)
    assert rows.shape == (3, 30 * 66) and rows.dtype == torch.float64
    scale = np.sqrt(2 * GN.weights.goal)
    rng = np.random.default_rng(0)
    for _ in range(3):
        v = torch.as_tensor(rng.standard_normal((30, 66)) * 5e-5, dtype=torch.float32)
        with torch.no_grad():
            ahead, back = (kp(roll(delta + s * v))[-1, WRIST].double() for s in (1.0, -1.0))
        finite = (ahead - back) / 2
        linear = rows @ v.double().reshape(-1) / scale
        assert float((linear - finite).norm()) < 0.05 * float(finite.norm()), (linear, finite)
    # The same rows under other weights: a cycle whose weights moved (off_limb_control
    # follows a gate) reads its predecessor's rows right.
    plain = gn.goal_rows_at(MotionProblem(GN, task, dtype=torch.float32), delta, GN.solver)
    base = weighted_gn.control_channel_weights() != 1
    assert bool(base.any())
    torch.testing.assert_close(plain, rows, rtol=1e-6, atol=1e-9)
    # Not goal-only (an obstacle term): no rows to carry.
    scene = Scene([Sphere(goal + np.array([0.0, 0.0, 1.0]), 0.1)])
    assert gn.goal_rows_at(MotionProblem(GN, task, scene=scene, dtype=torch.float32),
                           delta, GN.solver) is None


def test_a_speculative_carried_step_costs_one_pass(shipped, make_history, key_points):
    # With the goal point the previous solution is expected at, the carried step's
    # trials ride in the pass that evaluates the start point: one rollout in all,
    # and the same decrease as the step taken after it (two rollouts).
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.1, 0.15])
    # Without probes: the speculative step takes the carried rows as they are.
    cfg = GN.with_solver(max_iterations=1, max_evaluations=2, secant_steps=0,
                         speculative_step=True, carried_probes=0)
    first = solve(roll, kp, 30, goal, cfg, batched=True, dtype=torch.float32)
    moved = goal + np.array([0.02, 0.0, 0.0])
    network = roll.predict(30)
    with torch.no_grad():
        at = kp(first.aux['states'])[-1, WRIST].double()

    def second(point):
        counting = CountingRollout(roll)
        task = HumanTask(counting, kp, 30, goal=moved, goal_index=WRIST, batched=True,
                         reference_states=network)
        result = MotionProblem(cfg, task, dtype=torch.float32).solve(
            first.variables, goal_rows=first.goal_rows, goal_point=point)
        return result, counting

    plain, counting = second(None)
    assert counting.passes == 2 and plain.iterations == 1
    # Off (the default), a goal point changes nothing.
    task = HumanTask(CountingRollout(roll), kp, 30, goal=moved, goal_index=WRIST, batched=True,
                     reference_states=network)
    MotionProblem(cfg.with_solver(speculative_step=False), task, dtype=torch.float32).solve(
        first.variables, goal_rows=first.goal_rows, goal_point=torch.zeros(3))
    assert task.rollout.passes == 2
    speculative, counting = second(at)                      # the point is known exactly here
    assert counting.passes == 1 and counting.backward_passes == 0
    assert speculative.iterations == 1 and speculative.linearisations == 0
    assert speculative.cost_final < 0.8 * speculative.cost_initial
    assert speculative.cost_final == pytest.approx(plain.cost_final, rel=0.05)
    # An expectation far off: its trials do not lower the cost, the step is taken
    # again from the true point (one pass more), as without one.
    off, counting = second(at + torch.tensor([0.5, -0.5, 0.5], dtype=torch.float64))
    assert counting.passes == 2 and off.iterations == 1
    assert off.cost_final < off.cost_initial


def test_a_costlier_base_position_moves_the_base_less_at_the_reference_optimum(
        standing_gru, key_points):
    """c_c weighting delta's base-position channels: the solver's scaled variables
    reach L-BFGS's optimum of the weighted cost, and that optimum pushes the base less."""
    roll, _ = standing_gru
    goal = wrist_goal(roll, key_points, 20)
    weighted = GN.replace(base_position_control=100.0)
    reference = solve(roll, key_points, 20, goal, LBFGS.replace(base_position_control=100.0))
    result = solve(roll, key_points, 20, goal, weighted)
    plain = solve(roll, key_points, 20, goal, GN.replace(base_position_control=1.0))
    assert not result.fell_back
    assert result.cost_final <= 1.02 * reference.cost_final
    # the reported cost is the weighted one, for the returned delta
    delta = result.variables['delta']
    weights = torch.ones(66, dtype=torch.float64)
    weights[:3] = 100.0
    assert float(result.terms['control']) == pytest.approx(float((delta ** 2 * weights).sum()))
    base = lambda r: float(r.variables['delta'][:, :3].norm())  # noqa: E731
    assert base(result) < 0.5 * base(plain)
    wrist = key_points(result.aux['states'])[-1, WRIST]
    assert float((wrist - torch.tensor(goal)).norm()) < 0.02
    # A goal on the pelvis is the base's to carry: the plain ||delta||^2.
    pelvis = HumanTask(roll, key_points, 20, goal=goal, goal_index=PELVIS)
    assert MotionProblem(weighted, pelvis).control_weights is None


def test_probes_make_stale_goal_rows_exact_on_their_span(shipped, make_history, key_points):
    # Rows from another history (a slower walk, as a previous cycle's would be) are
    # corrected by the probes to the goal point's true derivative along their span
    # and delta's, and end closer to the exact rows at the new point.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.1, 0.15])
    stale_roll = shipped.prepare(make_history(30, speed=0.02))
    cfg = GN.with_solver(max_iterations=1, secant_steps=0)
    task = HumanTask(roll, kp, 30, goal=goal, goal_index=WRIST, batched=True)
    problem = MotionProblem(cfg, task, dtype=torch.float32)
    stale_task = HumanTask(stale_roll, kp, 30, goal=goal, goal_index=WRIST, batched=True)
    delta = torch.full((30, 66), 2e-4)
    stale = gn.goal_rows_at(MotionProblem(cfg, stale_task, dtype=torch.float32), delta, cfg.solver)
    exact = gn.goal_rows_at(problem, delta, cfg.solver)
    layout = gn._solve_layout(problem, cfg.solver)
    z = layout.z_from_delta(delta)
    v = layout.flat(z, None)
    directions, length = gn._probe_directions(problem, layout, stale, v, 3)
    assert directions.shape == (10, 30 * 66) and 0 < length
    torch.testing.assert_close(directions @ directions.T, torch.eye(10, dtype=torch.float64))
    probed = gn._carried_linearisation(problem, layout, gn._Prior(layout, problem), z, v, stale,
                                       3).rows
    # On the span: the exact rows' derivative, to the secant's curvature.
    along = (probed - exact) @ directions.T
    assert float(along.norm()) < 0.05 * float((exact @ directions.T).norm())
    assert float((probed - exact).norm()) < 0.9 * float((stale - exact).norm())
    # No profiles (one): the rows and delta only, 4 directions.
    assert gn._probe_directions(problem, layout, stale, v, 1)[0].shape[0] == 4


class BatchSizes(CountingRollout):
    """A batched rollout that records the batch of every pass without a gradient."""

    def __init__(self, roll):
        super().__init__(roll)
        self.plain_batches = []

    def __call__(self, delta):
        if not (torch.is_grad_enabled() and delta.requires_grad):
            self.plain_batches.append(int(delta.shape[0]) if delta.dim() == 3 else 1)
        return super().__call__(delta)


@pytest.mark.parametrize('trial_steps', [1, 3, 5])
def test_trial_steps_set_the_rows_of_each_trial_batch(shipped, make_history, key_points,
                                                      trial_steps):
    # Each trial batch holds solver.trial_steps candidates (batch rows); with
    # fewer, each pass is shorter and the solve still brings the cost down.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.2, 0.25])
    counting = BatchSizes(roll)
    cfg = GN.with_solver(max_iterations=3, secant_steps=0, trial_steps=trial_steps)
    result = solve(counting, kp, 30, goal, cfg, batched=True, dtype=torch.float32)
    assert counting.plain_batches, 'no trial pass'
    assert max(counting.plain_batches) == trial_steps
    assert result.cost_final < 0.2 * result.cost_initial


@pytest.mark.parametrize('carried_steps', [1, 3, 5])
def test_a_carried_model_takes_its_own_trial_batch(shipped, make_history, key_points,
                                                   carried_steps):
    # solver.carried_trial_steps candidates after carried goal rows, trial_steps
    # after an exact linearisation.
    roll, kp, goal = walking_goal(shipped, make_history, key_points, [0.05, -0.1, 0.15])
    cfg = GN.with_solver(max_iterations=1, secant_steps=0, trial_steps=5,
                         carried_trial_steps=carried_steps, carried_probes=0)
    exact = BatchSizes(roll)
    first = solve(exact, kp, 30, goal, cfg, batched=True, dtype=torch.float32)
    assert first.linearisations == 1 and exact.plain_batches[-1] == 5
    carried = BatchSizes(roll)
    task = HumanTask(carried, kp, 30, goal=goal + np.array([0.02, 0.0, 0.0]),
                     goal_index=WRIST, batched=True)
    result = MotionProblem(cfg, task, dtype=torch.float32).solve(first.variables,
                                                                  goal_rows=first.goal_rows)
    assert result.linearisations == 0 and carried.backward_passes == 0
    assert carried.plain_batches[-1] == carried_steps        # the trial, after the start point
    assert result.cost_final < result.cost_initial


def test_trial_steps_must_be_one_three_or_five():
    from hmp_ros.optim.config import ConfigError
    for bad in (0, 2, 4, 6, True, 'five'):
        for key in ('trial_steps', 'carried_trial_steps'):
            with pytest.raises(ConfigError, match=key):
                OptimizationConfig.from_dict({'solver': {key: bad}})
    assert OptimizationConfig.from_dict({'solver': {'trial_steps': 3}}).solver.trial_steps == 3
