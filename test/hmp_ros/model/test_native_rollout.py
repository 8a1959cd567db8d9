"""The native rollout computes the torch loop's rollout, and its absence changes nothing."""

import pytest
import torch

from hmp_ros.model.fused_decoder import FusedDecoder
from hmp_ros.model.native import build
from hmp_ros.model.native.rollout import NativeRollout


def _native_or_skip(decoder):
    if decoder.native is None:
        reason = build.unavailable_reason('gru_rollout') or 'not built'
        if build.disabled():
            pytest.skip(reason)
        pytest.fail(f'the native rollout did not build: {reason}')
    return decoder.native


def _encoded(net, make_windows, batch, seed):
    """(history, velocities, hidden) of ``batch`` synthetic windows, float32."""
    history = torch.as_tensor(make_windows(batch, 30, seed=seed))
    with torch.no_grad():
        velocities, hidden = net.encode(history)
    return history, velocities, hidden


def _states_and_gradients(net, native, encoded, horizon, seed):
    """States and d(weighted sum)/d delta of one rollout, native or torch loops."""
    history, velocities, hidden = encoded
    batch = history.shape[0]
    decoder = FusedDecoder(net, native=native)
    if native:
        _native_or_skip(decoder)
    weights = torch.randn(batch, horizon, 66, generator=torch.Generator().manual_seed(seed))
    delta = (0.01 * torch.randn(batch, horizon, 66, generator=torch.Generator().manual_seed(seed + 1))
             ).requires_grad_(True)
    states = decoder.decode(history[:, -1], velocities[:, -1], hidden, horizon, delta)
    (states * weights).sum().backward()
    return states.detach(), delta.grad


@pytest.mark.parametrize('velocity_skip,persists', [(False, True), (True, True), (True, False)])
@pytest.mark.parametrize('batch', [1, 5, 8])     # passes of two rows: 5 ends on one alone
def test_native_rollout_equals_the_torch_loop(tiny_network, make_windows, velocity_skip, persists,
                                              batch):
    net = tiny_network(hidden=40, layers=3, velocity_skip=velocity_skip).float()
    net.delta_persists = persists
    history, velocities, hidden = _encoded(net, make_windows, batch, 6)
    native = FusedDecoder(net)
    _native_or_skip(native)
    plain = FusedDecoder(net, native=False)
    assert plain.native is None
    delta = 0.01 * torch.randn(batch, 14, 66, generator=torch.Generator().manual_seed(1))
    for d in (delta, None):
        expected = plain.decode(history[:, -1], velocities[:, -1], hidden, 12, d)
        got = native.decode(history[:, -1], velocities[:, -1], hidden, 12, d)
        assert got.shape == expected.shape == (batch, 12, 66)
        scale = float(expected.abs().max())
        assert float((got - expected).abs().max()) <= 1e-5 * max(1.0, scale)
    # The rollout depends on delta (a kernel that ignored it would pass the above with d None).
    moved = native.decode(history[:, -1], velocities[:, -1], hidden, 12, 2 * delta)
    assert float((moved - got).abs().max()) > 1e-3


@pytest.mark.parametrize('velocity_skip,persists', [(False, True), (True, True), (True, False)])
@pytest.mark.parametrize('batch', [1, 4, 7])
def test_native_gradients_equal_the_torch_loop(tiny_network, make_windows, velocity_skip, persists,
                                               batch):
    net = tiny_network(hidden=40, layers=3, velocity_skip=velocity_skip).float()
    net.delta_persists = persists
    encoded = _encoded(net, make_windows, batch, 7)
    found = [_states_and_gradients(net, native, encoded, 11, 4) for native in (True, False)]
    (s_native, g_native), (s_torch, g_torch) = found
    assert float((s_native - s_torch).abs().max()) <= 1e-5 * max(1.0, float(s_torch.abs().max()))
    scale = float(g_torch.abs().max())
    assert scale > 0
    assert float((g_native - g_torch).abs().max()) <= 1e-4 * scale
    # delta_k acts on step k and later: step 0's gradient holds every later weight.
    assert float(g_native[:, 0].abs().max()) > float(g_native[:, -1].abs().max())


def test_float64_keeps_the_torch_path(tiny_network):
    assert NativeRollout.create(FusedDecoder(tiny_network(hidden=16, layers=2).double())) is None
    assert FusedDecoder(tiny_network(hidden=16, layers=2)).native is None


def test_a_failed_build_falls_back_with_its_reason(tiny_network, make_windows, tmp_path,
                                                   monkeypatch):
    # A compiler that cannot build (here: one that always fails) leaves the torch loop.
    failing = tmp_path / 'failing-cc'
    failing.write_text('#!/bin/sh\necho "no such target" >&2\nexit 1\n')
    failing.chmod(0o755)
    monkeypatch.setenv('CC', str(failing))
    monkeypatch.setenv('HMP_NATIVE_CACHE', str(tmp_path / 'cache'))
    monkeypatch.delenv('HMP_NO_NATIVE', raising=False)
    build.forget()
    try:
        net = tiny_network(hidden=16, layers=2).float()
        decoder = FusedDecoder(net)
        assert decoder.native is None
        assert 'no such target' in build.unavailable_reason('gru_rollout')
        history, velocities, hidden = _encoded(net, make_windows, 1, 5)
        with torch.no_grad():
            expected = net.decode(history[:, -1], velocities[:, -1], hidden, 6)
        got = decoder.decode(history[:, -1], velocities[:, -1], hidden, 6)
        assert torch.allclose(got, expected, atol=1e-5)
    finally:
        build.forget()


def test_the_library_is_built_once_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv('HMP_NATIVE_CACHE', str(tmp_path / 'cache'))
    monkeypatch.delenv('HMP_NO_NATIVE', raising=False)
    build.forget()
    try:
        if build.load('gru_rollout') is None:
            pytest.fail(f"no native build: {build.unavailable_reason('gru_rollout')}")
        built = sorted((tmp_path / 'cache').glob('gru_rollout-*.so'))
        assert len(built) == 1
        stamp = built[0].stat().st_mtime_ns
        build.forget()
        assert build.load('gru_rollout') is not None
        assert built[0].stat().st_mtime_ns == stamp        # loaded from the cache, not rebuilt
        assert sorted((tmp_path / 'cache').glob('*')) == built   # no temporary left behind
    finally:
        build.forget()


def test_hmp_no_native_turns_it_off(tiny_network, monkeypatch):
    monkeypatch.setenv('HMP_NO_NATIVE', '1')
    assert FusedDecoder(tiny_network(hidden=16, layers=2).float()).native is None
    assert build.unavailable_reason('gru_rollout') == 'HMP_NO_NATIVE is set'


def test_the_shipped_model_rolls_out_the_same(make_windows):
    # The real sizes (3 x 256, 66-D): panels fill exactly and the AVX2 gates run.
    from hmp_ros.model.predictor import MotionPredictor
    from hmp_ros.resources import models_path

    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    decoder = predictor.decoder
    _native_or_skip(decoder)
    rollout = predictor.prepare(make_windows(1, 30, seed=8)[0])
    delta = 0.002 * torch.randn(5, 30, 66, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        got = rollout(delta)
        native, decoder.native = decoder.native, None
        try:
            expected = rollout(delta)
        finally:
            decoder.native = native
    assert float((got - expected).abs().max()) <= 1e-4
    assert float((got - expected).abs().max()) > 0      # two paths, not one twice


def test_the_portable_build_computes_the_same(tiny_network, make_windows, tmp_path, monkeypatch):
    # Without -march=native the kernel's plain C path runs (no AVX2 on x86-64's
    # baseline); it must give the same values and gradients as the torch loops.
    monkeypatch.setenv('HMP_NATIVE_PORTABLE', '1')
    monkeypatch.setenv('HMP_NATIVE_CACHE', str(tmp_path / 'cache'))
    monkeypatch.delenv('HMP_NO_NATIVE', raising=False)
    build.forget()
    try:
        net = tiny_network(hidden=24, layers=3, velocity_skip=True).float()
        encoded = _encoded(net, make_windows, 3, 9)
        found = [_states_and_gradients(net, native, encoded, 9, 6) for native in (True, False)]
        assert torch.allclose(found[0][0], found[1][0], atol=1e-5)
        assert torch.allclose(found[0][1], found[1][1], atol=1e-4 * float(found[1][1].abs().max()))
        assert len(list((tmp_path / 'cache').glob('gru_rollout-*.so'))) == 1
    finally:
        build.forget()


def test_a_row_is_the_same_whatever_else_is_in_its_batch(tiny_network, make_windows):
    # The solver compares rows computed in different batches (a trial alone, or
    # beside others): the kernel forms each row's sums in one order, so a row
    # rolled out alone and inside a batch of five (one history broadcast over
    # the batch of delta) is the same bits.
    net = tiny_network(hidden=32, layers=3, velocity_skip=True).float()
    history, velocities, hidden = _encoded(net, make_windows, 1, 10)
    decoder = FusedDecoder(net)
    _native_or_skip(decoder)
    delta = 0.01 * torch.randn(5, 10, 66, generator=torch.Generator().manual_seed(8))
    batch = decoder.decode(history[:, -1], velocities[:, -1], hidden, 10, delta)
    for i in range(5):
        alone = decoder.decode(history[:, -1], velocities[:, -1], hidden, 10, delta[i:i + 1])
        assert torch.equal(alone[0], batch[i])


def test_a_non_finite_delta_gives_non_finite_states_as_the_torch_loop_does(tiny_network,
                                                                           make_windows):
    # The solver falls back on non-finite rollouts: the kernel must not hide a
    # NaN (its exp clamps its argument, which must keep a NaN a NaN).
    net = tiny_network(hidden=16, layers=2, velocity_skip=True).float()
    history, velocities, hidden = _encoded(net, make_windows, 1, 11)
    delta = torch.zeros(2, 6, 66)
    delta[1, 2, 7] = float('nan')
    found = []
    for native in (True, False):
        decoder = FusedDecoder(net, native=native)
        if native:
            _native_or_skip(decoder)
        found.append(decoder.decode(history[:, -1], velocities[:, -1], hidden, 6, delta))
    for states in found:
        assert bool(torch.isfinite(states[0]).all())
        assert bool(torch.isfinite(states[1, :2]).all())
        assert not bool(torch.isfinite(states[1, 3:]).any())
    assert torch.equal(torch.isfinite(found[0]), torch.isfinite(found[1]))
