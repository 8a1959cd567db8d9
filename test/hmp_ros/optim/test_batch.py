"""Batched human problems: the same optimum as solving each window alone."""

import numpy as np
import torch

from hmp_ros.kinematics import HumanModel
from hmp_ros.optim.batch import BatchHumanProblem, batch_key_points
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.optim.experiments import optimize_goal
from hmp_ros.scene.primitives import Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX
from hmp_ros.synth import synthesize
from hmp_ros import state as state_layout

HORIZON = 12


class IntegratingRollout(torch.nn.Module):
    """A small real recurrent rollout: a fixed random GRU whose output
    velocity is integrated from the last state, with delta added."""

    def __init__(self, last_states):
        super().__init__()
        torch.manual_seed(0)
        self.cell = torch.nn.GRUCell(66, 24).double()
        self.out = torch.nn.Linear(24, 66).double()
        torch.nn.init.normal_(self.out.weight, std=0.002)
        self.last = torch.as_tensor(last_states, dtype=torch.float64)

    def forward(self, delta):
        state, h = self.last, torch.zeros(self.last.shape[:-1] + (24,), dtype=torch.float64)
        out = []
        for k in range(delta.shape[-2]):
            h = self.cell(state, h)
            state = state + self.out(h) + delta[..., k, :]
            out.append(state)
        return torch.stack(out, dim=-2)


def _setup():
    states = synthesize(4, seed=5)
    expmap = state_layout.urdf_to_expmap(states, time_axis=0)
    last = expmap[[40, 80, 110]]
    models = [HumanModel.default(),
              HumanModel({j: 1.1 * np.asarray(o) for j, o in HumanModel.default().offsets.items()}),
              HumanModel.default()]
    # The paper's plain ||delta||^2: the toy rollout drifts the whole body over a
    # metre from the goal, which only the base can carry back.
    config = OptimizationConfig.default().with_solver(max_iterations=200).replace(
        base_position_control=1.0)
    goals = []
    for b, model in enumerate(models):
        now = model.torch_key_points(torch.as_tensor(last[b]))
        goals.append((now[KEY_POINT_INDEX['rWrist']] + torch.tensor([0.25, -0.1, 0.3])).numpy())
    return last, models, config, np.stack(goals)


def test_batched_solution_matches_window_by_window():
    last, models, config, goals = _setup()
    rollout = IntegratingRollout(last)
    offsets = np.stack([m.offset_array for m in models])
    index = [KEY_POINT_INDEX['rWrist']] * 3
    batch = BatchHumanProblem(config, rollout, batch_key_points(offsets), HORIZON, goals, index)
    result = batch.solve()
    assert not result.fell_back.any()
    for b, model in enumerate(models):
        single = IntegratingRollout(last[b])
        states, _ = optimize_goal(single, lambda s, m=model: m.torch_key_points(s), goals[b],
                                  index[b], HORIZON, config, dtype=torch.float64)
        alone = model.torch_key_points(states)[-1, index[b]]
        together = result.key_points[b, -1, index[b]]
        before = model.torch_key_points(single(torch.zeros(HORIZON, 66, dtype=torch.float64)))[-1, index[b]]
        goal = torch.as_tensor(goals[b])
        assert torch.linalg.norm(together - goal) < 0.3 * torch.linalg.norm(before - goal)
        # The same trade-off optimum as the window solved alone.
        assert torch.linalg.norm(together - alone) < 1e-3


def test_batched_key_points_use_each_subjects_segments():
    _, models, _, _ = _setup()
    states = torch.as_tensor(state_layout.urdf_to_expmap(synthesize(1, seed=2)[:5]))
    batched = batch_key_points(np.stack([m.offset_array for m in models]))(
        states[None].expand(3, -1, -1))
    for b, model in enumerate(models):
        torch.testing.assert_close(batched[b], model.torch_key_points(states))


def test_obstacle_pushes_points_out_and_bad_windows_fall_back():
    last, models, config, goals = _setup()
    rollout = IntegratingRollout(last)
    offsets = np.stack([m.offset_array for m in models])
    index = [KEY_POINT_INDEX['rWrist']] * 3
    plain = BatchHumanProblem(config, rollout, batch_key_points(offsets), HORIZON, goals, index).solve()
    # A sphere on the middle of window 0's goal-only wrist path.
    centre = plain.key_points[0, HORIZON // 2, index[0]].numpy()
    scenes = [Scene([Sphere(center=centre, radius=0.08)]), None, None]
    config_o = config.with_weights(obstacle=100.0)
    avoided = BatchHumanProblem(config_o, rollout, batch_key_points(offsets), HORIZON, goals, index,
                                scenes=scenes).solve(plain.delta)
    sdf = scenes[0].sdf
    assert sdf(plain.key_points[0]).min() < 0
    assert sdf(avoided.key_points[0]).min() > sdf(plain.key_points[0]).min() + 0.03
    # Window 1 has a goal nobody can reach from a NaN start: it is reverted alone.
    goals_bad = goals.copy()
    goals_bad[1] = np.nan
    broken = BatchHumanProblem(config, rollout, batch_key_points(offsets), HORIZON, goals_bad, index)
    result = broken.solve()
    assert result.fell_back[1]
    torch.testing.assert_close(result.delta[1], torch.zeros(HORIZON, 66, dtype=torch.float64))


def test_control_weights_the_base_position_only_for_goals_off_the_base():
    # A hand goal pays base_position_control for delta's base position; a pelvis
    # goal, which the base has to carry, the paper's plain ||delta||^2.
    last, models, _, goals = _setup()
    config = OptimizationConfig.default().replace(base_position_control=1000.0)
    offsets = np.stack([m.offset_array for m in models])
    index = [KEY_POINT_INDEX['rWrist'], KEY_POINT_INDEX['pelvis'], KEY_POINT_INDEX['lWrist']]
    batch = BatchHumanProblem(config, IntegratingRollout(last), batch_key_points(offsets),
                              HORIZON, goals, index)
    delta = torch.zeros(3, HORIZON, 66, dtype=torch.float64)
    delta[:, :, 0] = 1e-3                       # base x only
    with torch.no_grad():
        cost, _, _ = batch.per_window(delta)
        moved = batch.key_points_fn(batch.rollout(delta))[torch.arange(3), -1, batch.goal_index]
    goal_part = config.weights.goal * ((moved - batch.goals) ** 2).sum(dim=1)
    control = (cost - goal_part) / (config.weights.control * HORIZON * 1e-6)
    np.testing.assert_allclose(control.numpy(), [config.base_position_control, 1.0,
                                                 config.base_position_control], rtol=1e-6)
