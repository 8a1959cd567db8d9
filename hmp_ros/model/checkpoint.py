"""Checkpoints of the motion network that cannot execute code when loaded.

Format: one safetensors file. Its tensors are the network weights
(``model.<name>``) and, in resume checkpoints, the Adam state
(``optimizer.<param>.<key>``). Its metadata holds

* ``hmp_ros``: the configuration as JSON -- ``format_version``, the state
  layout (``state_names`` = :data:`hmp_ros.skeleton.STATE_NAMES`), the
  ``state_convention`` (:data:`STATE_CONVENTION`: what a zero joint angle means),
  ``representation`` (``'expmap'``), ``rate`` (Hz), the ``observed`` and
  ``predicted`` window lengths trained on, the ``network`` (hidden, layers,
  velocity_skip), the ``normalization`` statistics, ``training`` information
  and, for resuming, ``resume`` (epoch, batch, optimiser hyper-parameters);
* ``sha256``: a digest of all tensors, so a corrupted file is detected.

Loading validates all of it and raises :class:`CheckpointError` (a
``ValueError``) naming the file for anything missing, mismatched, truncated
or corrupt. A torch pickle (``.pt``, a dict with ``config`` and
``state_dict``) is only ever opened with ``torch.load(weights_only=True)``; a
pickle that would construct arbitrary objects (run code) is refused.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Optional

import torch

from ..skeleton import STATE_NAMES
from .network import MotionNetwork, NetworkConfig
from .normalization import Normalization

FORMAT_VERSION = 1
METADATA_KEY = 'hmp_ros'
REPRESENTATION = 'expmap'
# Joint angles are zero at the human model's zero pose and bones carry no twist
# (hmp_ros.retarget). Checkpoints without the field were trained on the earlier
# states (angles taken from each capture's local frames) and would be fed
# states they never saw.
STATE_CONVENTION = 'model-zero/minimal-rotation'


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the file."""


@dataclass
class ModelSpec:
    """Everything but the weights: what a checkpoint's config describes."""
    network: NetworkConfig
    normalization: Normalization
    rate: float = 30.0
    observed: int = 30
    predicted: int = 30
    training: Dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> Dict[str, Any]:
        return {
            'format_version': FORMAT_VERSION,
            'state_names': list(STATE_NAMES),
            'representation': REPRESENTATION,
            'state_convention': STATE_CONVENTION,
            'rate': float(self.rate),
            'observed': int(self.observed),
            'predicted': int(self.predicted),
            'network': self.network.to_dict(),
            'normalization': self.normalization.to_dict(),
            'training': self.training,
        }

    def build(self) -> MotionNetwork:
        return MotionNetwork(self.network, self.normalization)


@dataclass
class Checkpoint:
    path: Path
    spec: ModelSpec
    state_dict: Dict[str, torch.Tensor]
    optimizer_state: Optional[Dict[str, Any]] = None
    resume: Optional[Dict[str, Any]] = None

    def network(self) -> MotionNetwork:
        net = self.spec.build()
        net.load_state_dict(self.state_dict)
        return net


# -- helpers ------------------------------------------------------------------

def _digest(tensors: Dict[str, torch.Tensor]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(name.encode())
        h.update(str(t.dtype).encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def _optimizer_tensors(state: Dict[str, Any]):
    tensors, scalars = {}, {}
    for index, entries in state['state'].items():
        for key, value in entries.items():
            if torch.is_tensor(value):
                tensors[f'optimizer.{index}.{key}'] = value.detach().cpu().contiguous()
            else:
                scalars[f'{index}.{key}'] = value
    return tensors, {'param_groups': state['param_groups'], 'scalars': scalars}


def _optimizer_state(tensors: Dict[str, torch.Tensor], info: Dict[str, Any]):
    state: Dict[int, Dict[str, Any]] = {}
    for name, value in tensors.items():
        _, index, key = name.split('.', 2)
        state.setdefault(int(index), {})[key] = value
    for name, value in info.get('scalars', {}).items():
        index, key = name.split('.', 1)
        state.setdefault(int(index), {})[key] = value
    return {'state': state, 'param_groups': info['param_groups']}


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + '.', suffix='.tmp', dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a checkpoint is no secret
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# -- saving -------------------------------------------------------------------

def save_checkpoint(path, network: MotionNetwork, spec: ModelSpec,
                    optimizer: Optional[torch.optim.Optimizer] = None,
                    resume: Optional[Dict[str, Any]] = None) -> Path:
    """Write ``network`` (+ optimiser state for resuming) to ``path``.

    ``.pt``/``.pth`` paths get a plain-tensor torch file (loadable with
    ``weights_only=True``); anything else is safetensors (the default).
    """
    path = Path(path)
    tensors = {f'model.{k}': v.detach().cpu().contiguous() for k, v in network.state_dict().items()}
    config = spec.to_dict()
    if optimizer is not None:
        opt_tensors, opt_info = _optimizer_tensors(optimizer.state_dict())
        tensors.update(opt_tensors)
        config['optimizer'] = opt_info
    if resume is not None:
        config['resume'] = resume
    text = json.dumps(config, sort_keys=True)
    if path.suffix in ('.pt', '.pth'):
        blob = {'config': text, 'state_dict': tensors, 'sha256': _digest(tensors)}
        _atomic_write(path, lambda tmp: torch.save(blob, tmp))
    else:
        from safetensors.torch import save_file
        meta = {METADATA_KEY: text, 'sha256': _digest(tensors)}
        _atomic_write(path, lambda tmp: save_file(tensors, tmp, metadata=meta))
    return path


# -- loading ------------------------------------------------------------------

def _read_safetensors(path: Path):
    from safetensors import safe_open
    try:
        with safe_open(str(path), framework='pt', device='cpu') as f:
            meta = f.metadata() or {}
            tensors = {name: f.get_tensor(name) for name in f.keys()}
    except Exception as exc:  # SafetensorError, OSError, ...: truncated/garbled
        raise CheckpointError(f'{path}: not a readable safetensors checkpoint '
                              f'(truncated or corrupt?): {exc}') from None
    if METADATA_KEY not in meta:
        raise CheckpointError(f'{path}: safetensors file without {METADATA_KEY!r} metadata; '
                              'not an hmp_ros motion-network checkpoint')
    return meta[METADATA_KEY], meta.get('sha256'), tensors


def _read_pickle(path: Path):
    try:
        blob = torch.load(str(path), map_location='cpu', weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f'{path}: refused: this pickle holds objects other than plain tensors and '
            f'containers (loading it could run code); only weights-only checkpoints '
            f'are accepted ({str(exc).splitlines()[0]})') from None
    except Exception as exc:
        raise CheckpointError(f'{path}: not a readable torch checkpoint (truncated or '
                              f'corrupt?): {exc}') from None
    if not isinstance(blob, dict) or 'config' not in blob or 'state_dict' not in blob:
        raise CheckpointError(f'{path}: torch file without config/state_dict; '
                              'not an hmp_ros motion-network checkpoint')
    tensors = blob['state_dict']
    if not isinstance(tensors, dict) or not all(
            isinstance(k, str) and torch.is_tensor(v) for k, v in tensors.items()):
        raise CheckpointError(f'{path}: state_dict must map names to tensors')
    config = blob['config']
    if isinstance(config, dict):
        config = json.dumps(config)
    return config, blob.get('sha256'), tensors


def _is_torch_file(path: Path) -> bool:
    """Whether ``path`` is a torch file (a zip, or a bare pickle) rather than safetensors.

    A safetensors file starts with its JSON header's length (8 bytes, little
    endian) and then the header's ``{``; that is checked first, because the
    length's first bytes can be anything, ``PK`` or 0x80 included (a
    checkpoint whose metadata happened to be 0x...80 bytes long was once
    taken for a pickle)."""
    with open(path, 'rb') as f:
        head = f.read(9)
        size = os.fstat(f.fileno()).st_size
    if len(head) == 9 and head[8:9] == b'{':
        length = int.from_bytes(head[:8], 'little')
        if 8 + length <= size:
            return False
    return head[:4] == b'PK\x03\x04' or (head[:1] == b'\x80' and head[1:2] in b'\x02\x03\x04\x05')


def _require(cond: bool, path: Path, message: str) -> None:
    if not cond:
        raise CheckpointError(f'{path}: {message}')


def _parse_spec(path: Path, config: Dict[str, Any]) -> ModelSpec:
    _require(isinstance(config, dict), path, 'configuration is not a JSON object')
    version = config.get('format_version')
    _require(version == FORMAT_VERSION, path,
             f'unsupported format_version {version!r} (this code reads {FORMAT_VERSION})')
    names = config.get('state_names')
    _require(isinstance(names, list), path, 'configuration lacks the state layout (state_names)')
    if tuple(names) != STATE_NAMES:
        diff = next((i for i, (a, b) in enumerate(zip(names, STATE_NAMES)) if a != b),
                    min(len(names), len(STATE_NAMES)))
        raise CheckpointError(
            f'{path}: state layout mismatch: the checkpoint has {len(names)} states, '
            f'this code {len(STATE_NAMES)}; first difference at index {diff} '
            f'({names[diff] if diff < len(names) else None!r} vs '
            f'{STATE_NAMES[diff] if diff < len(STATE_NAMES) else None!r})')
    rep = config.get('representation')
    _require(rep == REPRESENTATION, path,
             f'representation {rep!r}, expected {REPRESENTATION!r}')
    convention = config.get('state_convention')
    old = "joint angles from each capture's local frames, hmp_ros before the subject-independent state"
    _require(convention == STATE_CONVENTION, path,
             f'trained on another state convention ({convention or old}); this code uses '
             f'{STATE_CONVENTION!r}: retrain it (scripts/train_default.sh) on data converted '
             f'by this version')
    rate = config.get('rate')
    _require(isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0, path,
             f'invalid rate {rate!r}')
    for key in ('observed', 'predicted'):
        value = config.get(key)
        _require(isinstance(value, int) and not isinstance(value, bool) and value >= 2, path,
                 f'invalid {key} length {value!r}')
    try:
        network = NetworkConfig(**config['network'])
        normalization = Normalization.from_dict(config['normalization'])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f'{path}: invalid network/normalisation configuration: {exc}') from None
    training = config.get('training', {})
    _require(isinstance(training, dict), path, 'training information is not an object')
    return ModelSpec(network, normalization, float(rate), config['observed'],
                     config['predicted'], training)


def load_checkpoint(path) -> Checkpoint:
    """Read and validate a checkpoint; raises :class:`CheckpointError`."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'{path}: no such checkpoint file')
    if _is_torch_file(path):
        text, digest, tensors = _read_pickle(path)
    else:
        text, digest, tensors = _read_safetensors(path)
    try:
        config = json.loads(text)
    except (TypeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f'{path}: configuration is not valid JSON: {exc}') from None
    spec = _parse_spec(path, config)
    if digest is not None and digest != _digest(tensors):
        raise CheckpointError(f'{path}: corrupt: the tensors do not match the stored sha256 digest')
    model_state = {k[len('model.'):]: v for k, v in tensors.items() if k.startswith('model.')}
    opt_tensors = {k: v for k, v in tensors.items() if k.startswith('optimizer.')}
    stray = set(tensors) - {f'model.{k}' for k in model_state} - set(opt_tensors)
    _require(not stray, path, f'unexpected tensors {sorted(stray)[:5]}')

    expected = {k: v.shape for k, v in spec.build().state_dict().items()}
    missing = sorted(set(expected) - set(model_state))
    extra = sorted(set(model_state) - set(expected))
    _require(not missing and not extra, path,
             f'weights do not match a {spec.network.layers} x {spec.network.hidden} network: '
             f'missing {missing[:5]}, unexpected {extra[:5]}')
    for name, shape in expected.items():
        got = model_state[name].shape
        _require(got == shape, path,
                 f'tensor {name!r} has shape {tuple(got)}, the configuration '
                 f'({spec.network.layers} x {spec.network.hidden}) needs {tuple(shape)}')
        _require(model_state[name].is_floating_point()
                 and bool(torch.isfinite(model_state[name]).all()),
                 path, f'tensor {name!r} is not finite floating point (corrupt?)')

    optimizer_state = None
    if 'optimizer' in config:
        try:
            optimizer_state = _optimizer_state(opt_tensors, config['optimizer'])
        except (KeyError, ValueError, TypeError) as exc:
            raise CheckpointError(f'{path}: malformed optimiser state: {exc}') from None
    return Checkpoint(path, spec, model_state, optimizer_state, config.get('resume'))
