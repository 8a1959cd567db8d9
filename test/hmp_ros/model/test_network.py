"""The network's δ wiring, its gradient and its training pass."""

import numpy as np
import pytest
import torch

from hmp_ros.model.network import MotionNetwork, NetworkConfig, parse_size


def history_tensor(make_windows, n=3, frames=30, seed=0):
    return torch.from_numpy(make_windows(n, frames, seed)).double()


@pytest.mark.parametrize('skip', [False, True])
def test_zero_delta_is_the_plain_prediction(tiny_network, make_windows, skip):
    net = tiny_network(velocity_skip=skip)
    history = history_tensor(make_windows)
    plain = net.predict(history, 12)
    zero = net.predict(history, 12, torch.zeros(3, 12, 66, dtype=torch.float64))
    assert plain.shape == (3, 12, 66)
    assert torch.equal(plain, zero)


@pytest.mark.parametrize('k', [0, 4, 11])
def test_delta_k_changes_step_k_and_later_only(tiny_network, make_windows, k):
    net = tiny_network()
    history = history_tensor(make_windows)
    horizon = 12
    plain = net.predict(history, horizon)
    delta = torch.zeros(3, horizon, 66, dtype=torch.float64)
    delta[:, k, 10] = 0.05  # one joint angle of step k
    moved = net.predict(history, horizon, delta)
    assert torch.equal(moved[:, :k], plain[:, :k])
    # step k moves by exactly δ_k (the residual connection) ...
    assert torch.allclose(moved[:, k] - plain[:, k], delta[:, k], atol=1e-12)
    # ... and every later step differs in more than that one value, through
    # the fed-back input.
    for later in range(k + 1, horizon):
        change = (moved[:, later] - plain[:, later]).abs()
        change[:, 10] = 0
        assert (change.amax(dim=-1) > 1e-8).all()


def test_delta_is_velocity_input_of_the_next_step(tiny_network, make_windows):
    """ŝ_k = ŝ_{k-1} + v̂_k + δ_k and the next input carries v̂_k + δ_k."""
    net = tiny_network()
    history = history_tensor(make_windows)
    delta = torch.randn(3, 5, 66, dtype=torch.float64) * 0.01
    out = net.predict(history, 5, delta)
    # Replay step by step with the public pieces.
    velocities, hidden = net.encode(history)
    state, v = history[:, -1], velocities[:, -1]
    for k in range(5):
        fed = v + delta[:, k]
        state = state + fed
        assert torch.allclose(out[:, k], state, atol=1e-12)
        o, hidden = net.gru(net._inputs(state, fed)[:, None], hidden)
        v = net._velocity(o[:, 0], v)


def test_gradient_wrt_delta_matches_finite_differences(tiny_network, make_windows):
    net = tiny_network(hidden=12, layers=2)
    history = history_tensor(make_windows, n=2)
    horizon = 6
    weights = torch.randn(2, horizon, 66, dtype=torch.float64, generator=torch.Generator().manual_seed(3))

    def objective(delta):
        return (net.predict(history, horizon, delta) ** 2 * weights).sum()

    delta = (torch.randn(2, horizon, 66, dtype=torch.float64) * 0.01).requires_grad_(True)
    objective(delta).backward()
    grad = delta.grad.clone()
    assert torch.isfinite(grad).all() and grad.abs().max() > 0
    rng = np.random.default_rng(0)
    eps = 1e-6
    for _ in range(25):
        b, t, d = rng.integers(2), rng.integers(horizon), rng.integers(66)
        plus, minus = delta.detach().clone(), delta.detach().clone()
        plus[b, t, d] += eps
        minus[b, t, d] -= eps
        numeric = (objective(plus) - objective(minus)).item() / (2 * eps)
        assert numeric == pytest.approx(grad[b, t, d].item(), rel=1e-5, abs=1e-7)


def test_gradient_wrt_delta_is_causal(tiny_network, make_windows):
    """d ŝ_j / d δ_k = 0 for k > j."""
    net = tiny_network()
    history = history_tensor(make_windows, n=1)
    delta = torch.zeros(1, 8, 66, dtype=torch.float64, requires_grad=True)
    out = net.predict(history, 8, delta)
    out[:, 3].sum().backward()
    assert (delta.grad[:, 4:] == 0).all()
    assert (delta.grad[:, :4].abs().sum(-1) > 0).all()


def test_training_pass_reconstructs_then_predicts(tiny_network, make_windows):
    net = tiny_network()
    window = torch.from_numpy(make_windows(2, 20)).double()
    est = net(window, observed=8)
    assert est.shape == (2, 18, 66)
    # The prediction part equals predict() on the observed frames.
    assert torch.allclose(est[:, 6:], net.predict(window[:, :8], 12), atol=1e-12)
    # The reconstruction is teacher-forced: frame t+1 = frame t + v̂ (never
    # its own earlier estimate), so changing an observed frame only changes
    # reconstructions from there on.
    changed = window.clone()
    changed[:, 5, 20] += 0.1
    est2 = net(changed, observed=8)
    assert torch.equal(est2[:, :3], est[:, :3])  # frames 2, 3, 4
    assert not torch.equal(est2[:, 3:6], est[:, 3:6])


def test_base_position_is_never_an_input(tiny_network, make_windows):
    """Moving the whole motion in the world changes nothing but the base position."""
    net = tiny_network()
    history = history_tensor(make_windows)
    shifted = history.clone()
    shifted[..., :3] += torch.tensor([5.0, -3.0, 0.2], dtype=torch.float64)
    a, b = net.predict(history, 10), net.predict(shifted, 10)
    assert torch.allclose(b[..., 3:], a[..., 3:], atol=1e-10)
    assert torch.allclose(b[..., :3] - a[..., :3],
                          torch.tensor([5.0, -3.0, 0.2], dtype=torch.float64).expand(3, 10, 3),
                          atol=1e-10)


def test_config_validation():
    with pytest.raises(ValueError):
        NetworkConfig(hidden=0)
    with pytest.raises(ValueError):
        NetworkConfig(layers=2.5)
    with pytest.raises(ValueError):
        MotionNetwork(NetworkConfig(8, 1)).predict(torch.zeros(1, 1, 66), 3)


@pytest.mark.parametrize('persists', [True, False])
def test_delta_through_the_velocity_skip(tiny_network, make_windows, persists):
    """With the skip and a silent output layer the network keeps its velocity.
    A one-step δ then either repeats in every later velocity (the paper's
    acceleration term: the displacement grows by δ each step) or displaces
    every later state by δ once (the 'velocity' mode)."""
    net = tiny_network(velocity_skip=True)
    net.delta_persists = persists
    with torch.no_grad():
        net.out.weight.zero_()
        net.out.bias.zero_()
        net.velocity_mean.zero_()
    history = history_tensor(make_windows)
    plain = net.predict(history, 10)
    delta = torch.zeros(3, 10, 66, dtype=torch.float64)
    delta[:, 3, 20] = 0.05
    moved = net.predict(history, 10, delta)
    assert torch.allclose(moved[:, :3], plain[:, :3], atol=1e-12)
    steps = torch.arange(1, 8, dtype=torch.float64) if persists else torch.ones(7, dtype=torch.float64)
    expected = torch.zeros(3, 7, 66, dtype=torch.float64)
    expected[:, :, 20] = 0.05 * steps
    assert torch.allclose(moved[:, 3:] - plain[:, 3:], expected, atol=1e-12)


def test_parse_size():
    assert parse_size('3x256') == (3, 256)
    assert parse_size('1x32') == (1, 32)
    for bad in ('3x', 'x128', '0x128', '3x0', ' 3x128', '3X128', '3x128x2'):
        with pytest.raises(ValueError, match='LAYERSxHIDDEN'):
            parse_size(bad)


def test_noise_level_tells_clean_motion_from_noisy_and_still(make_windows):
    from hmp_ros.model.augmentation import input_noise
    from hmp_ros.model.network import (NOISE_LEVEL_CENTRE, NOISE_LEVEL_FLOOR, NOISE_LEVEL_SPREAD,
                                       noise_level)

    rng = np.random.default_rng(4)
    clean = torch.as_tensor(make_windows(8, 30, seed=4), dtype=torch.float64)
    levels = {scale: noise_level(clean + torch.as_tensor(input_noise(clean.shape, rng, scale)))
              for scale in (0.25, 1.0, 4.0)}
    quiet = noise_level(clean)
    assert (levels[0.25] > quiet).all()
    assert (levels[1.0] > levels[0.25]).all() and (levels[4.0] > levels[1.0]).all()
    # White noise of sigma s: third differences of RMS sqrt(20) s, whatever the motion.
    expected = (np.log(np.sqrt(20) * 0.005 * 4.0) - NOISE_LEVEL_CENTRE) / NOISE_LEVEL_SPREAD
    assert levels[4.0].numpy() == pytest.approx(expected, abs=0.1)
    floor = (np.log(NOISE_LEVEL_FLOOR) - NOISE_LEVEL_CENTRE) / NOISE_LEVEL_SPREAD
    still = clean[:, :1].expand(-1, 30, -1)
    assert noise_level(still).numpy() == pytest.approx(floor)
    assert noise_level(clean[:, :3]).numpy() == pytest.approx(floor)   # too short to tell
    # A few jumpy channels (a foot strike) do not read as noise: the median over channels.
    jumpy = clean.clone()
    jumpy[:, 15, 3:9] += 0.2
    assert (noise_level(jumpy) < levels[0.25]).all()


def test_noise_level_input_is_read_by_the_encoder_only(tiny_network, make_windows):
    net = tiny_network(hidden=16, layers=2, velocity_skip=True, noise_level_input=True)
    assert net.gru.input_size == 130 and net.config.input_dim == 130
    history = torch.as_tensor(make_windows(2, 30, seed=2), dtype=torch.float64)
    with torch.no_grad():
        net.gru.weight_ih_l0[:, -1] = 0.0
        blind = net.predict(history, 10)
        net.gru.weight_ih_l0[:, -1] = 1.0
        seeing = net.predict(history, 10)
        # The decoder reads 0 in that input: its weights then act through the encoder alone.
        velocities, hidden = net.encode(history)
        net.gru.weight_ih_l0[:, -1] = 5.0
        decoded = net.decode(history[:, -1], velocities[:, -1], hidden, 10)
    assert not torch.allclose(blind, seeing)
    torch.testing.assert_close(decoded, seeing)
    inputs = net._inputs(history[:, 1:], history[:, 1:] - history[:, :-1], torch.tensor([0.5, -1.0]))
    assert inputs.shape == (2, 29, 130)
    assert (inputs[0, :, -1] == 0.5).all() and (inputs[1, :, -1] == -1.0).all()
    assert (net._inputs(history[:, -1], history[:, -1])[..., -1] == 0).all()
    plain = tiny_network(hidden=16, layers=2)
    assert plain.gru.input_size == 129
    with pytest.raises(ValueError, match='noise_level_input'):
        NetworkConfig(noise_level_input=1)
