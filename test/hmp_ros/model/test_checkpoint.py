"""Checkpoints: round trip, validation errors, refusal of code-running pickles."""

import json
import os
import struct

import pytest
import torch

from hmp_ros.model.checkpoint import (CheckpointError, ModelSpec, load_checkpoint,
                                      save_checkpoint)
from hmp_ros.model.predictor import MotionPredictor


@pytest.fixture
def saved(tmp_path, tiny_network):
    net = tiny_network(hidden=16, layers=2).float()
    spec = ModelSpec(net.config, net.normalization, rate=30.0, observed=30, predicted=30,
                     training={'note': 'test'})
    path = save_checkpoint(tmp_path / 'net.safetensors', net, spec)
    return path, net, spec


def read_safetensors(path):
    """(header dict, header length, data bytes) of a safetensors file."""
    raw = path.read_bytes()
    n = struct.unpack('<Q', raw[:8])[0]
    return json.loads(raw[8:8 + n]), raw[8 + n:]


def write_safetensors(path, header, data):
    text = json.dumps(header).encode()
    path.write_bytes(struct.pack('<Q', len(text)) + text + data)


def test_round_trip_gives_the_same_predictions(saved, make_windows):
    path, net, spec = saved
    ckpt = load_checkpoint(path)
    assert ckpt.spec.network == spec.network
    assert ckpt.spec.normalization.is_close(spec.normalization)
    assert ckpt.spec.training == {'note': 'test'}
    assert ckpt.spec.rate == 30.0 and ckpt.spec.observed == 30
    history = make_windows(2, 30)
    predictor = MotionPredictor.from_checkpoint(path)
    direct = MotionPredictor(net, spec)
    a = predictor.predict(history, 40)
    b = direct.predict(history, 40)
    assert torch.equal(a, b)
    # the weights really were loaded (a fresh network predicts otherwise)
    fresh = MotionPredictor(spec.build(), spec)
    assert not torch.allclose(fresh.predict(history, 40), a)


def test_metadata_carries_the_configuration(saved):
    from hmp_ros.skeleton import STATE_NAMES
    path, _, _ = saved
    header, _ = read_safetensors(path)
    config = json.loads(header['__metadata__']['hmp_ros'])
    assert config['state_names'] == list(STATE_NAMES)
    assert config['representation'] == 'expmap'
    assert config['network'] == {'hidden': 16, 'layers': 2, 'velocity_skip': False,
                                 'noise_level_input': False}
    assert len(config['normalization']['velocity_std']) == 66
    assert len(config['normalization']['state_mean']) == 63


def test_truncated_file_is_refused(saved):
    path, _, _ = saved
    raw = path.read_bytes()
    for cut in (4, 100, len(raw) - 10):
        bad = path.with_name(f'cut{cut}.safetensors')
        bad.write_bytes(raw[:cut])
        with pytest.raises(CheckpointError, match=bad.name):
            load_checkpoint(bad)


def test_corrupt_bytes_are_detected(saved):
    path, _, _ = saved
    header, data = read_safetensors(path)
    data = bytearray(data)
    data[len(data) // 2] ^= 0x55
    bad = path.with_name('flipped.safetensors')
    write_safetensors(bad, header, bytes(data))
    with pytest.raises(CheckpointError, match='corrupt'):
        load_checkpoint(bad)
    garbage = path.with_name('garbage.safetensors')
    garbage.write_bytes(os.urandom(2000))
    with pytest.raises(CheckpointError, match='garbage.safetensors'):
        load_checkpoint(garbage)


def edit_config(path, name, edit):
    header, data = read_safetensors(path)
    config = json.loads(header['__metadata__']['hmp_ros'])
    edit(config)
    header['__metadata__']['hmp_ros'] = json.dumps(config)
    bad = path.with_name(name)
    write_safetensors(bad, header, data)
    return bad


def test_mismatched_layout_representation_or_shape_is_refused(saved):
    path, _, _ = saved

    def swap(c):
        c['state_names'][6], c['state_names'][7] = c['state_names'][7], c['state_names'][6]
    with pytest.raises(CheckpointError, match='layout mismatch'):
        load_checkpoint(edit_config(path, 'swapped.safetensors', swap))
    with pytest.raises(CheckpointError, match='layout mismatch'):
        load_checkpoint(edit_config(path, 'short.safetensors',
                                    lambda c: c.update(state_names=c['state_names'][:60])))
    with pytest.raises(CheckpointError, match='representation'):
        load_checkpoint(edit_config(path, 'euler.safetensors',
                                    lambda c: c.update(representation='euler')))
    # A model of the earlier state convention (no field) would be fed states it never saw.
    with pytest.raises(CheckpointError, match='another state convention.*retrain'):
        load_checkpoint(edit_config(path, 'old.safetensors', lambda c: c.pop('state_convention')))
    with pytest.raises(CheckpointError, match='shape'):
        load_checkpoint(edit_config(path, 'wide.safetensors',
                                    lambda c: c['network'].update(hidden=32)))
    with pytest.raises(CheckpointError, match='missing'):
        load_checkpoint(edit_config(path, 'deep.safetensors',
                                    lambda c: c['network'].update(layers=3)))
    with pytest.raises(CheckpointError, match='normalisation'):
        load_checkpoint(edit_config(path, 'stats.safetensors',
                                    lambda c: c['normalization'].update(velocity_std=[1.0] * 65)))


def test_foreign_safetensors_and_missing_file(tmp_path):
    from safetensors.torch import save_file
    foreign = tmp_path / 'foreign.safetensors'
    save_file({'w': torch.zeros(3)}, str(foreign))
    with pytest.raises(CheckpointError, match='not an hmp_ros'):
        load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match='no such'):
        load_checkpoint(tmp_path / 'absent.safetensors')
    assert issubclass(CheckpointError, ValueError)


class _Exploit:
    """Unpickling this calls os.system, which would create a file."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f'touch {self.marker}',))


def test_malicious_pickle_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / 'pwned'
    evil = tmp_path / 'evil.pt'
    torch.save({'config': '{}', 'state_dict': {}, 'payload': _Exploit(marker)}, evil)
    # The pickle really is armed: an unsafe load would create the file.
    assert not marker.exists()
    with pytest.raises(CheckpointError, match='refused'):
        load_checkpoint(evil)
    with pytest.raises(CheckpointError):
        MotionPredictor.from_checkpoint(evil)
    assert not marker.exists()
    # (sanity check of the test itself: the payload is live)
    torch.load(evil, weights_only=False)
    assert marker.exists()


def test_weights_only_torch_checkpoint_loads(saved, tmp_path, make_windows):
    path, net, spec = saved
    pt = save_checkpoint(tmp_path / 'net.pt', net, spec)
    history = make_windows(1, 30)
    assert torch.equal(MotionPredictor.from_checkpoint(pt).predict(history, 5),
                       MotionPredictor.from_checkpoint(path).predict(history, 5))
    truncated = tmp_path / 'cut.pt'
    truncated.write_bytes(pt.read_bytes()[:500])
    with pytest.raises(CheckpointError, match='cut.pt'):
        load_checkpoint(truncated)


def test_optimizer_state_round_trip(tmp_path, tiny_network):
    net = tiny_network().float()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    net(torch.randn(2, 10, 66), 5).pow(2).mean().backward()
    opt.step()
    spec = ModelSpec(net.config, net.normalization)
    path = save_checkpoint(tmp_path / 'last.safetensors', net, spec, opt,
                           resume={'epoch': 2, 'batch': 7})
    ckpt = load_checkpoint(path)
    assert ckpt.resume == {'epoch': 2, 'batch': 7}
    restored = torch.optim.Adam(ckpt.network().parameters(), lr=1e-3)
    restored.load_state_dict(ckpt.optimizer_state)
    for a, b in zip(opt.state_dict()['state'].values(), restored.state_dict()['state'].values()):
        for key in ('exp_avg', 'exp_avg_sq', 'step'):
            assert torch.equal(torch.as_tensor(a[key]), torch.as_tensor(b[key]))


@pytest.mark.parametrize('first_bytes', [b'\x80', b'PK'])
def test_a_header_length_that_looks_like_a_torch_file_still_loads(tmp_path, tiny_network,
                                                                   first_bytes):
    # safetensors starts with its header's length; when its low bytes happen to
    # read 0x80 (a pickle's first byte) or 'PK' (a zip's), the file is still
    # safetensors. The note is grown until the header has such a length.
    net = tiny_network(hidden=16, layers=2).float()
    mask = (1 << (8 * len(first_bytes))) - 1
    want = int.from_bytes(first_bytes, 'little')

    def save(pad):
        spec = ModelSpec(net.config, net.normalization, training={'note': 'x' * pad})
        path = save_checkpoint(tmp_path / 'net.safetensors', net, spec)
        return path, struct.unpack('<Q', path.read_bytes()[:8])[0]

    _, length = save(0)
    target = length + ((want - length) & mask)
    for pad in range(max(0, target - length - 16), target - length + 16):
        path, length_now = save(pad)
        if length_now & mask == want:
            break
    assert path.read_bytes()[:len(first_bytes)] == first_bytes
    assert load_checkpoint(path).spec.training['note'] == 'x' * pad


def test_the_noise_level_input_survives_a_round_trip(tmp_path, tiny_network, make_windows):
    net = tiny_network(hidden=16, layers=2, velocity_skip=True, noise_level_input=True).float()
    spec = ModelSpec(net.config, net.normalization, rate=30.0, observed=30, predicted=30)
    path = save_checkpoint(tmp_path / 'level.safetensors', net, spec)
    loaded = load_checkpoint(path)
    assert loaded.spec.network.noise_level_input
    history = make_windows(2, 30)
    torch.testing.assert_close(MotionPredictor.from_checkpoint(path).predict(history, 20),
                               MotionPredictor(net, spec).predict(history, 20))


def test_checkpoints_from_before_the_noise_level_input_load_without_it(saved):
    path, _, _ = saved
    header, data = read_safetensors(path)
    config = json.loads(header['__metadata__']['hmp_ros'])
    del config['network']['noise_level_input']
    header['__metadata__']['hmp_ros'] = json.dumps(config)
    write_safetensors(path, header, data)
    assert load_checkpoint(path).spec.network.noise_level_input is False
