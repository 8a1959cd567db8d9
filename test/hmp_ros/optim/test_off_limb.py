"""States off a hand goal's limb taken from the network's own prediction."""

import numpy as np
import pytest
import torch

from hmp_ros.model.predictor import MotionPredictor, PreparedRollout
from hmp_ros.optim import HumanTask, MotionProblem, OptimizationConfig
from hmp_ros.optim.off_limb import OffLimbFromNetwork
from hmp_ros.resources import models_path
from hmp_ros.skeleton import JOINT_NAMES, KEY_POINT_INDEX, limb_of, rotation_slice

D = torch.float64
WRIST = KEY_POINT_INDEX['rWrist']


def channels_of(joints, base=False):
    """(66,) bool: the rotations of ``joints``, and the base's six channels."""
    on = torch.zeros(66, dtype=torch.bool)
    on[:6] = base
    for joint in joints:
        on[rotation_slice(JOINT_NAMES.index(joint) + 1)] = True
    return on


def limb_channels(key_point='rWrist'):
    return channels_of(limb_of(key_point))


def test_the_mask_follows_the_gates():
    cfg = OptimizationConfig()
    on = limb_channels()
    standing = cfg.off_limb_state_mask(WRIST, base_travel=0.0, goal_reach=0.3)
    assert torch.all(standing[on] == 1.0) and torch.all(standing[~on] == 0.0)
    # Half way on the travel gate: half of each off-limb channel is the rollout's.
    half = cfg.off_limb_state_mask(WRIST, base_travel=0.2, goal_reach=0.3)
    assert torch.all(half[on] == 1.0) and torch.allclose(half[~on], torch.full((int((~on).sum()),), 0.5, dtype=D))
    assert cfg.off_limb_share(0.2, 0.6) == pytest.approx(0.25)
    # Walking, beyond reach, unknown, a pelvis goal, or the paper's states: no mask.
    assert cfg.off_limb_state_mask(WRIST, 0.5, 0.3) is None
    assert cfg.off_limb_state_mask(WRIST, 0.0, 0.9) is None
    assert cfg.off_limb_state_mask(WRIST, None, 0.3) is None
    assert cfg.off_limb_state_mask(KEY_POINT_INDEX['pelvis'], 0.0, 0.0) is None
    assert cfg.replace(off_limb_states='optimised').off_limb_state_mask(WRIST, 0.0, 0.3) is None
    # Independent of c_c's weight: the paper's c_c with the network's states is a set-up.
    assert cfg.replace(off_limb_control=1.0).off_limb_state_mask(WRIST, 0.0, 0.3) is not None


def test_blended_states_off_the_limb_are_the_networks_own(standing_gru):
    roll, _ = standing_gru
    task = HumanTask(roll, None, 12)
    on = limb_channels()
    mask = on.to(D)
    mask[~on] = 0.25
    blended = OffLimbFromNetwork(roll, mask, task)
    delta = 0.01 * torch.randn(12, 66, generator=torch.Generator().manual_seed(3), dtype=D)
    reference = roll(torch.zeros(12, 66, dtype=D))
    raw = roll(delta)
    # The network reacts off the limb (else the test would show nothing).
    assert float((raw[:, ~on] - reference[:, ~on]).abs().max()) > 1e-3
    states = blended(delta)
    torch.testing.assert_close(states[:, on], raw[:, on])
    torch.testing.assert_close(states[:, ~on], reference[:, ~on] + 0.25 * (raw - reference)[:, ~on])
    torch.testing.assert_close(task.reference_states, reference)   # computed once, kept
    calls = roll.calls
    blended(delta)
    assert roll.calls == calls + 1
    # Gradients reach delta through the limb's states alone where the mask is 0.
    full = OffLimbFromNetwork(roll, on.to(D), HumanTask(roll, None, 12))
    leaf = delta.clone().requires_grad_(True)
    full(leaf)[:, ~on].sum().backward()
    assert leaf.grad is None or float(leaf.grad.abs().max()) == 0.0
    with pytest.raises(ValueError, match='66 values'):
        OffLimbFromNetwork(roll, torch.ones(60), task)
    with pytest.raises(ValueError, match=r'in \[0, 1\]'):
        OffLimbFromNetwork(roll, 2 * torch.ones(66), task)
    with pytest.raises(ValueError, match='one .T, 66. delta at a time'):
        blended(delta[None])


@pytest.mark.parametrize('method', ['gauss_newton', 'lbfgs'])
def test_a_standing_persons_hand_goal_moves_the_limb_alone(standing_gru, key_points, method):
    """The solved prediction keeps every state off the wrist's limb at the network's
    own; with 'optimised' (the paper) the network's reaction moves them."""
    roll, hist = standing_gru
    on = limb_channels()
    with torch.no_grad():
        reference = roll(torch.zeros(10, 66, dtype=D))
        start = key_points(torch.as_tensor(hist[-1:], dtype=D))[0]
    goal = (start[WRIST] + torch.tensor([0.1, 0.3, -0.15], dtype=D)).numpy()   # 0.4 m from the base
    moved = {}
    for states in ('network', 'optimised'):
        cfg = OptimizationConfig().replace(off_limb_states=states, standing_lower_body='network'
                                           ).with_solver(method=method, max_iterations=30)
        task = HumanTask(roll, key_points, 10, goal=goal, goal_index=WRIST,
                         start_points=start.numpy(), base_travel=0.0)
        result = MotionProblem(cfg, task, dtype=D).solve()
        assert not result.fell_back
        solved = result.aux['states']
        wrist = key_points(solved)[-1, WRIST]
        assert float(torch.linalg.norm(wrist - torch.as_tensor(goal))) < 0.5 * 0.35   # at least halfway
        moved[states] = float((solved[:, ~on] - reference[:, ~on]).abs().max())
    assert moved['network'] < 1e-9 < 1e-3 < moved['optimised']


def lower_body_channels():
    return channels_of(('lHip', 'lKnee', 'lAnkle', 'lToe', 'rHip', 'rKnee', 'rAnkle', 'rToe'),
                       base=True)


def test_the_lower_body_hold_follows_the_gates():
    held = OptimizationConfig()
    lower = lower_body_channels()
    hold = held.lower_body_hold(WRIST, base_travel=0.0, goal_reach=0.3)
    assert torch.all(hold[lower] == 1.0) and torch.all(hold[~lower] == 0.0)
    half = held.lower_body_hold(WRIST, base_travel=0.2, goal_reach=0.3)
    assert torch.allclose(half[lower], torch.full((int(lower.sum()),), 0.5, dtype=D))
    # Nothing held: 'network', walking, a pelvis goal, or the paper's states.
    assert held.replace(standing_lower_body='network').lower_body_hold(WRIST, 0.0, 0.3) is None
    assert OptimizationConfig().standing_lower_body == 'held'       # the default
    assert held.lower_body_hold(WRIST, 0.5, 0.3) is None
    assert held.lower_body_hold(KEY_POINT_INDEX['pelvis'], 0.0, 0.0) is None
    assert held.replace(off_limb_states='optimised').lower_body_hold(WRIST, 0.0, 0.3) is None


@pytest.mark.parametrize('method', ['gauss_newton', 'lbfgs'])
def test_a_held_lower_body_stays_at_the_networks_first_frame(standing_gru, key_points, method):
    """standing_lower_body 'held': the base and legs stay where the network's first
    frame has them for the whole horizon; the rest off the limb is the network's
    own, and the wrist still goes to its goal."""
    roll, hist = standing_gru
    on, lower = limb_channels(), lower_body_channels()
    rest = ~on & ~lower
    with torch.no_grad():
        reference = roll(torch.zeros(10, 66, dtype=D))
        start = key_points(torch.as_tensor(hist[-1:], dtype=D))[0]
    # The network moves the lower body over the horizon (else the test shows nothing).
    assert float((reference[:, lower] - reference[:1, lower]).abs().max()) > 1e-3
    goal = (start[WRIST] + torch.tensor([0.1, 0.3, -0.15], dtype=D)).numpy()
    cfg = OptimizationConfig().replace(standing_lower_body='held').with_solver(
        method=method, max_iterations=30)
    task = HumanTask(roll, key_points, 10, goal=goal, goal_index=WRIST,
                     start_points=start.numpy(), base_travel=0.0)
    result = MotionProblem(cfg, task, dtype=D).solve()
    assert not result.fell_back and task.state_hold is not None
    solved = result.aux['states']
    torch.testing.assert_close(solved[:, lower], reference[:1, lower].expand(10, -1))
    torch.testing.assert_close(solved[:, rest], reference[:, rest])
    wrist = key_points(solved)[-1, WRIST]
    assert float(torch.linalg.norm(wrist - torch.as_tensor(goal))) < 0.5 * 0.35


def test_a_pelvis_goal_keeps_the_paper_rollout(standing_gru, key_points):
    roll, hist = standing_gru
    start = key_points(torch.as_tensor(hist[-1:], dtype=D))[0].numpy()
    task = HumanTask(roll, key_points, 10, goal=start[KEY_POINT_INDEX['pelvis']] + [0.2, 0, 0],
                     goal_index=KEY_POINT_INDEX['pelvis'], start_points=start, base_travel=0.0)
    MotionProblem(OptimizationConfig(), task, dtype=D)
    assert task.rollout is roll


def test_batched_rollouts_and_companions_blend_in_one_pass(make_history):
    """With the shipped network's prepared rollout: the reference rides in the
    same batch, and companion histories come back as the network gives them."""
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    history = make_history(frames=predictor.observed, speed=0.0)
    earlier = np.stack([make_history(frames=predictor.observed, speed=0.002)])
    rollout = PreparedRollout(predictor, history, companions=earlier)
    dtype = rollout.dtype
    on = limb_channels()
    task = HumanTask(rollout, None, 30, batched=True)
    blended = OffLimbFromNetwork(rollout, on.to(D), task, batched=True)
    assert hasattr(blended, 'rollout_with_companions')
    delta = 0.004 * torch.randn(2, 30, 66, generator=torch.Generator().manual_seed(1)).to(dtype)
    companions = torch.zeros(1, 30, 66, dtype=dtype)
    states, others = blended.rollout_with_companions(delta, companions)
    with torch.no_grad():
        raw, raw_others = rollout.rollout_with_companions(delta, companions)
        reference = rollout(torch.zeros(1, 30, 66, dtype=dtype))[0]
    torch.testing.assert_close(task.reference_states, reference, atol=1e-5, rtol=0)
    torch.testing.assert_close(states[:, :, on], raw[:, :, on], atol=1e-5, rtol=0)
    torch.testing.assert_close(states[:, :, ~on], reference[None, :, ~on].expand(2, -1, -1),
                               atol=1e-5, rtol=0)
    torch.testing.assert_close(others, raw_others, atol=1e-5, rtol=0)
    assert float((raw[:, :, ~on] - reference[None, :, ~on]).abs().max()) > 1e-4
    torch.testing.assert_close(blended(delta[0]), states[0].detach(), atol=1e-5, rtol=0)
