"""HistoryStart: the decoder's start from the observed velocity and acceleration."""

import numpy as np
import pytest
import torch

from hmp_ros.model.checkpoint import ModelSpec
from hmp_ros.model.continuity import canonical_windows
from hmp_ros.model.history_start import NETWORK_START, HistoryStart
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.resources import models_path


def predictor_with(net, start):
    spec = ModelSpec(net.config, net.normalization, observed=30, predicted=30)
    return MotionPredictor(net, spec, dtype=torch.float64, start=start)


@pytest.fixture
def net(tiny_network):
    return tiny_network(velocity_skip=True)


@pytest.fixture
def history(make_windows):
    return torch.from_numpy(canonical_windows(make_windows(3, 30, seed=2).astype(np.float64)))


def test_network_start_is_the_plain_network(net, history):
    plain = predictor_with(net, NETWORK_START).predict(history, 20)
    with torch.no_grad():
        expected = net.predict(history, 20)
    assert torch.allclose(plain, expected, atol=1e-10)
    # The default start differs from it (else the rest of this file tests nothing).
    assert not torch.allclose(predictor_with(net, HistoryStart()).predict(history, 20), expected,
                              atol=1e-4)


@pytest.mark.parametrize('alpha, beta', [(0.5, 0.0), (1.0, 0.5)])
def test_first_frame_continues_the_observed_velocity_and_acceleration(net, history, alpha, beta):
    start = HistoryStart(acceleration_gain=alpha, network_gain=beta, residual_decay=0.6,
                         parts='all')
    first = predictor_with(net, start).predict(history, 5)[:, 0]
    v = history[:, -1] - history[:, -2]
    v_prev = history[:, -2] - history[:, -3]
    with torch.no_grad():
        velocities, _ = net.encode(history)
    # The network's correction at the last two steps (its velocity skip adds v).
    c0, c_prev = velocities[:, -1] - v, velocities[:, -2] - v_prev
    expected = history[:, -1] + v + alpha * (v - v_prev) + beta * (c0 - c_prev)
    assert torch.allclose(first, expected, atol=1e-10)


def test_the_encoders_miss_is_fed_back_as_a_fading_acceleration(net, history):
    rho = 0.6
    start = HistoryStart(acceleration_gain=0.5, network_gain=0.0, residual_decay=rho, parts='all')
    out = predictor_with(net, start).predict(history, 12)
    v = history[:, -1] - history[:, -2]
    v_prev = history[:, -2] - history[:, -3]
    with torch.no_grad():
        velocities, hidden = net.encode(history)
        miss = v - velocities[:, -2]                 # observed minus the encoder's prediction
        fade = torch.tensor([0.0] + [rho ** k for k in range(1, 12)], dtype=torch.float64)
        expected = net.decode(history[:, -1], v + 0.5 * (v - v_prev), hidden, 12,
                              miss[:, None] * fade[None, :, None])
    assert torch.allclose(out, expected, atol=1e-10)
    # Without the feedback the later frames differ, the first does not.
    quiet = predictor_with(net, HistoryStart(0.5, 0.0, 0.0, parts='all')).predict(history, 12)
    assert torch.allclose(quiet[:, 0], out[:, 0], atol=1e-12)
    assert not torch.allclose(quiet[:, 1:], out[:, 1:], atol=1e-6)


@pytest.mark.parametrize('parts, end', [('base', 6), ('base_position', 3)])
def test_only_the_named_parts_start_from_the_history(net, history, parts, end):
    mixed = predictor_with(net, HistoryStart(parts=parts)).predict(history, 10)
    whole = predictor_with(net, HistoryStart(parts='all')).predict(history, 10)
    plain = predictor_with(net, NETWORK_START).predict(history, 10)
    assert torch.allclose(mixed[:, 0, :end], whole[:, 0, :end], atol=1e-12)
    assert torch.allclose(mixed[:, 0, end:], plain[:, 0, end:], atol=1e-12)
    assert not torch.allclose(mixed[:, 0, :end], plain[:, 0, :end], atol=1e-6)


def test_a_jittery_history_keeps_the_networks_own_start(net, history):
    """Tracker noise makes the last velocity and acceleration unreliable: the start
    falls back to the network's own, fully at noisy_jitter and above."""
    start = HistoryStart()
    assert torch.allclose(start.trust(history), torch.ones(3, dtype=torch.float64))
    generator = torch.Generator().manual_seed(0)
    noisy = history + 0.01 * torch.randn(history.shape, generator=generator, dtype=history.dtype)
    assert (start.trust(noisy) == 0).all()
    out = predictor_with(net, start).predict(noisy, 10)
    assert torch.allclose(out, predictor_with(net, NETWORK_START).predict(noisy, 10), atol=1e-12)
    # Between the two levels the start is partly the history's.
    mild = history + 0.0028 * torch.randn(history.shape, generator=generator, dtype=history.dtype)
    trust = start.trust(mild)
    assert ((trust > 0) & (trust < 1)).all(), trust
    # Without the gate the noisy history starts from itself too.
    ungated = HistoryStart(clean_jitter=None, noisy_jitter=None)
    assert (ungated.trust(noisy) == 1).all()


def test_velocity_mode_feeds_the_running_sum():
    error = torch.randn(2, 66, dtype=torch.float64)
    start = HistoryStart()
    acceleration = start.fed_back(error, 10, delta_persists=True)
    velocity = start.fed_back(error, 10, delta_persists=False)
    assert torch.allclose(velocity, torch.cumsum(acceleration, dim=1))
    assert torch.count_nonzero(acceleration[:, 0]) == 0
    assert start.fed_back(None, 10, True) is None


def test_prepared_and_batched_rollouts_agree_and_pass_gradients(net, history):
    predictor = predictor_with(net, HistoryStart())
    rollout = predictor.prepare(history[1])
    delta = (1e-3 * torch.randn(2, 15, 66, dtype=torch.float64)).requires_grad_(True)
    batched = predictor.predict(history[1:2].expand(2, -1, -1), 15, delta)
    assert torch.allclose(rollout(delta), batched, atol=1e-10)
    assert torch.allclose(rollout.predict(15), predictor.predict(history[1], 15), atol=1e-10)
    # d(end-of-horizon base x) / dδ against central differences.
    rollout(delta)[:, -1, 0].sum().backward()
    probe = torch.zeros_like(delta)
    probe[0, 3, 10] = 1e-6
    with torch.no_grad():
        numeric = (rollout(delta + probe)[0, -1, 0] - rollout(delta - probe)[0, -1, 0]) / 2e-6
    assert float(delta.grad[0, 3, 10]) == pytest.approx(float(numeric), rel=1e-5, abs=1e-9)


@pytest.mark.parametrize('field, value', [('acceleration_gain', 1.5), ('network_gain', -0.1),
                                          ('residual_decay', True), ('enabled', 1),
                                          ('parts', 'joints'), ('clean_jitter', 0.05),
                                          ('noisy_jitter', None)])
def test_bad_gains_are_refused(field, value):
    with pytest.raises(ValueError, match=field if 'jitter' not in field else 'jitter'):
        HistoryStart(**{field: value})


def test_shipped_model_first_frame_beats_constant_velocity(real_clips):
    """On real walks the first frame started from the history is closer than
    constant velocity's, for the base and the joints (the held-out styles'
    figures: scripts/leave_one_style_out.py, benchmarks/first_frame_by_part.py)."""
    from hmp_ros import dataset

    windows = dataset.make_windows(real_clips, 30, 1, stride=5, dtype=np.float64)
    past, truth = windows[:, :30], windows[:, 30]
    constant = past[:, -1] + (past[:, -1] - past[:, -2])
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'),
                                                dtype=torch.float64)
    first = predictor.predict(past, 1)[:, 0].numpy()
    for part in (slice(0, 3), slice(6, 66)):
        ours, theirs = (np.linalg.norm(f[:, part] - truth[:, part], axis=-1).mean()
                        for f in (first, constant))
        assert ours < theirs
