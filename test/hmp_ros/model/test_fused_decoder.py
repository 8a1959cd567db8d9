"""The fused decoder computes the network's own decoder, values and gradients."""

import numpy as np
import pytest
import torch

from hmp_ros.model.fused_decoder import FusedDecoder


@pytest.mark.parametrize('velocity_skip,persists,level', [(False, True, False), (True, True, False),
                                                          (True, False, False), (True, True, True)])
@pytest.mark.parametrize('batch', [1, 3])
def test_rollout_matches_network_decode(tiny_network, make_windows, velocity_skip, persists,
                                        level, batch):
    net = tiny_network(hidden=16, layers=3, velocity_skip=velocity_skip, noise_level_input=level)
    net.delta_persists = persists
    history = torch.as_tensor(make_windows(batch, 30, seed=3), dtype=torch.float64)
    velocities, hidden = net.encode(history)
    fused = FusedDecoder(net)
    delta = (0.01 * torch.randn(batch, 12, 66, dtype=torch.float64)).requires_grad_(True)
    weights = torch.randn(batch, 12, 66, dtype=torch.float64)

    expected = net.decode(history[:, -1], velocities[:, -1], hidden, 12, delta)
    (expected * weights).sum().backward()
    expected_grad, delta.grad = delta.grad.clone(), None

    got = fused.decode(history[:, -1], velocities[:, -1], hidden, 12, delta)
    (got * weights).sum().backward()

    assert torch.allclose(got, expected, atol=1e-12)
    assert torch.allclose(delta.grad, expected_grad, atol=1e-10)
    # delta_k changes step k and later steps only: the gradient of step 5 is zero after it.
    delta.grad = None
    fused.decode(history[:, -1], velocities[:, -1], hidden, 12, delta)[:, 5].sum().backward()
    assert torch.count_nonzero(delta.grad[:, 6:]) == 0
    assert torch.count_nonzero(delta.grad[:, :6]) > 0


def test_without_delta_and_gradcheck(tiny_network, make_windows):
    net = tiny_network(hidden=8, layers=2)
    history = torch.as_tensor(make_windows(1, 30, seed=5), dtype=torch.float64)
    velocities, hidden = net.encode(history)
    fused = FusedDecoder(net)
    with torch.no_grad():
        expected = net.decode(history[:, -1], velocities[:, -1], hidden, 7)
    assert torch.allclose(fused.decode(history[:, -1], velocities[:, -1], hidden, 7), expected,
                          atol=1e-12)
    delta = (0.01 * torch.randn(1, 5, 66, dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda d: fused.decode(history[:, -1], velocities[:, -1], hidden, 5, d)[:, :, :9],
        (delta,))


def test_prepared_rollout_batches_one_history(tmp_path, make_windows):
    from hmp_ros.model.predictor import MotionPredictor
    from tiny_checkpoint import save_tiny_checkpoint

    windows = make_windows(8, 60, seed=1)
    predictor = MotionPredictor.from_checkpoint(
        save_tiny_checkpoint(tmp_path / 'm.safetensors', windows, seed=0), dtype=torch.float64)
    history = windows[0, :30].astype(np.float64)
    history[:, 3:6] += np.array([2 * np.pi, 0, 0])  # another exp-map branch of the base rotation
    rollout = predictor.prepare(history)
    deltas = 0.01 * torch.randn(3, 10, 66, dtype=torch.float64)
    batch = rollout(deltas)
    for i in range(3):
        assert torch.allclose(batch[i], predictor.predict(history, 10, deltas[i]), atol=1e-12)
    assert torch.allclose(rollout.predict(10), predictor.predict(history, 10), atol=1e-12)
    with pytest.raises(ValueError):
        rollout(torch.zeros(10, 65))


@pytest.mark.parametrize('velocity_skip,persists', [(False, True), (True, True), (True, False)])
def test_scripted_loops_equal_the_python_ones(tiny_network, make_windows, velocity_skip, persists):
    # The rollout and its backward pass run compiled by TorchScript; the same
    # functions run by Python (the fallback) give the same values and gradients.
    import torch.jit
    from hmp_ros.model import fused_decoder
    forward, backward = fused_decoder.loops(True)
    assert isinstance(forward, torch.jit.ScriptFunction)
    assert isinstance(backward, torch.jit.ScriptFunction)
    net = tiny_network(hidden=16, layers=3, velocity_skip=velocity_skip)
    net.delta_persists = persists
    history = torch.as_tensor(make_windows(2, 30, seed=4), dtype=torch.float64)
    velocities, hidden = net.encode(history)
    weights = torch.randn(2, 9, 66, dtype=torch.float64)
    found = []
    for script in (True, False):
        fused = FusedDecoder(net, script=script)
        delta = (0.01 * torch.randn(2, 9, 66, dtype=torch.float64,
                                    generator=torch.Generator().manual_seed(0))).requires_grad_(True)
        states = fused.decode(history[:, -1], velocities[:, -1], hidden, 9, delta)
        (states * weights).sum().backward()
        found.append((states.detach(), delta.grad))
    assert torch.allclose(found[0][0], found[1][0], atol=1e-12)
    assert torch.allclose(found[0][1], found[1][1], atol=1e-10)
    assert float(found[0][1].abs().max()) > 0
