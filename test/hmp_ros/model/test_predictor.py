"""MotionPredictor: shapes, batching, errors, branches, URDF convenience.

Latency is measured by benchmarks/bench_predictor.py, not here.
"""

import math

import numpy as np
import pytest
import torch

from hmp_ros import state as state_layout
from hmp_ros.model.checkpoint import ModelSpec
from hmp_ros.model.continuity import canonical_windows
from hmp_ros.model.predictor import MotionPredictor, PreparedRollout


@pytest.fixture
def predictor(tiny_network):
    net = tiny_network()
    spec = ModelSpec(net.config, net.normalization, observed=30, predicted=30)
    return MotionPredictor(net, spec, dtype=torch.float64)


def test_shapes_long_horizon_and_batch_of_people(predictor, make_windows):
    history = make_windows(3, 45)
    out = predictor.predict(history, 75)  # beyond the training horizon
    assert out.shape == (3, 75, 66) and torch.isfinite(out).all()
    # Batched = one by one: several people do not influence each other.
    for b in range(3):
        single = predictor.predict(history[b:b + 1], 75)
        assert torch.allclose(single[0], out[b], atol=1e-10)
    # A 2-D history is one person.
    assert torch.allclose(predictor.predict(history[1], 75), out[1], atol=1e-10)
    # Only the last `observed` frames are read.
    assert torch.allclose(predictor.predict(history[:, -30:], 75), out, atol=1e-10)
    assert torch.allclose(predictor.predict(torch.from_numpy(history), 75), out)


def test_clear_errors(predictor, make_windows):
    with pytest.raises(ValueError, match='at least 30'):
        predictor.predict(make_windows(2, 29), 10)
    with pytest.raises(ValueError, match='66'):
        predictor.predict(np.zeros((2, 30, 65)), 10)
    with pytest.raises(ValueError, match='horizon'):
        predictor.predict(make_windows(1, 30), 0)
    with pytest.raises(ValueError, match='delta'):
        predictor.predict(make_windows(2, 30), 10, torch.zeros(2, 9, 66))
    bad = make_windows(1, 30)
    bad[0, 3, 7] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        predictor.predict(bad, 5)


def test_gradients_flow_to_delta_only(predictor, make_windows):
    history = torch.from_numpy(make_windows(2, 30)).double().requires_grad_(True)
    delta = torch.zeros(2, 10, 66, dtype=torch.float64, requires_grad=True)
    out = predictor.predict(history, 10, delta)
    assert out.requires_grad
    out[:, -1, :3].sum().backward()
    assert delta.grad is not None and delta.grad.abs().sum() > 0
    assert all(p.grad is None for p in predictor.network.parameters())
    # Without a δ that needs grad the result is a plain inference tensor.
    assert not predictor.predict(history, 10).requires_grad


def test_history_on_another_exp_map_branch(predictor, make_windows):
    """The same motion written on another branch gets the same prediction, on its branch."""
    history = make_windows(2, 30, seed=4).astype(np.float64)
    canon = canonical_windows(history)
    other = canon.copy()
    rot = other[..., 3:].reshape(2, 30, 21, 3)
    rot[:, :, 0] += 2 * math.pi * rot[:, :, 0] / np.linalg.norm(rot[:, :, 0], axis=-1, keepdims=True)
    other[..., 3:] = rot.reshape(2, 30, 63)
    a = predictor.predict(canon, 20)
    b = predictor.predict(other, 20)
    assert torch.allclose(a[..., :3], b[..., :3], atol=1e-9)
    # the same rotations ...
    qa = state_layout.rotation_matrices(a)[1]
    qb = state_layout.rotation_matrices(b)[1]
    assert torch.allclose(qa, qb, atol=1e-9)
    # ... continuing the caller's exp-maps without a jump
    jump = (b[:, 0, 3:6] - torch.from_numpy(other[:, -1, 3:6])).norm(dim=-1)
    assert (jump < 0.5).all()


def test_predict_urdf(predictor, make_windows):
    expmap = canonical_windows(make_windows(2, 30).astype(np.float64))
    urdf = state_layout.expmap_to_urdf(expmap)
    out = predictor.predict_urdf(urdf, 15)
    assert isinstance(out, np.ndarray) and out.shape == (2, 15, 66)
    expected = state_layout.expmap_to_urdf(predictor.predict(expmap, 15).numpy())
    np.testing.assert_allclose(out, expected, atol=1e-6)


def test_companions_ride_in_the_same_pass(predictor, make_windows):
    """A prepared rollout with companion histories predicts each of them as
    predict() would, and its own rollouts are those of a rollout without them."""
    history = make_windows(3, 40)
    # One companion on another exp-map branch: the branch is per history.
    history[2, :, 3:6] *= (1 + 2 * math.pi / np.linalg.norm(history[2, -1, 3:6]))
    alone = predictor.prepare(history[0])
    rollout = PreparedRollout(predictor, history[0], companions=history[1:])
    assert rollout.companions == 2 and alone.companions == 0
    with torch.no_grad():
        own, others = rollout.rollout_with_companions(torch.zeros(1, 20, 66), torch.zeros(2, 20, 66))
    own = own[0]
    assert others.shape == (2, 20, 66)
    assert torch.allclose(own, alone.predict(20), atol=1e-10)
    assert torch.allclose(others, predictor.predict(history[1:], 20), atol=1e-10)
    delta = torch.randn(2, 20, 66, dtype=torch.float64) * 1e-3
    assert torch.allclose(rollout(delta), alone(delta), atol=1e-10)


def test_companion_rows_ride_in_a_delta_pass(predictor, make_windows):
    """rollout_with_companions gives the main rows of rollout(delta) and each
    companion row as a rollout of its own history with its delta; the gradient
    reaches the main delta only."""
    history = make_windows(3, 40)
    rollout = PreparedRollout(predictor, history[0], companions=history[1:])
    delta = (torch.randn(2, 20, 66, dtype=torch.float64) * 1e-3).requires_grad_(True)
    others = torch.randn(4, 20, 66, dtype=torch.float64) * 1e-3    # two per companion
    own, rows = rollout.rollout_with_companions(delta, others)
    assert own.shape == (2, 20, 66) and rows.shape == (4, 20, 66)
    assert torch.allclose(own, rollout(delta), atol=1e-10)
    for i in range(4):
        alone = predictor.prepare(history[1 + i % 2])(others[i])
        assert torch.allclose(rows[i], alone, atol=1e-10)
    own[:, -1, 0].sum().backward()
    assert delta.grad is not None and float(delta.grad.abs().sum()) > 0
    with pytest.raises(ValueError, match='multiple'):
        rollout.rollout_with_companions(delta, others[:3])
    with pytest.raises(ValueError, match='multiple'):
        predictor.prepare(history[0]).rollout_with_companions(delta, others)


def test_randomly_initialised_keeps_the_spec_and_the_rng(predictor, make_windows):
    torch.manual_seed(123)
    expected_next = torch.rand(3)
    torch.manual_seed(123)
    other = MotionPredictor.randomly_initialised(predictor, hidden=12, layers=2, seed=5)
    assert torch.equal(torch.rand(3), expected_next)        # the caller's RNG untouched
    assert (other.spec.network.hidden, other.spec.network.layers) == (12, 2)
    assert other.spec.network.velocity_skip == predictor.spec.network.velocity_skip
    assert other.spec.normalization is predictor.spec.normalization
    assert other.dtype == predictor.dtype and other.observed == predictor.observed
    again = MotionPredictor.randomly_initialised(predictor, hidden=12, layers=2, seed=5)
    history = make_windows(1, 30)
    assert torch.equal(other.predict(history, 10), again.predict(history, 10))
    third = MotionPredictor.randomly_initialised(predictor, hidden=12, layers=2, seed=6)
    assert not torch.equal(other.predict(history, 10), third.predict(history, 10))
