"""The human motion network of the seed paper and everything around it.

* :mod:`.network` -- the GRU encoder-decoder with control input δ
* :mod:`.loss` -- position + quaternion loss
* :mod:`.normalization` -- training statistics of inputs and outputs
* :mod:`.augmentation` -- random rotation about the vertical
* :mod:`.continuity` -- exp-map branches (canonical windows)
* :mod:`.checkpoint` -- safe, self-describing checkpoints
* :mod:`.predictor` -- :class:`MotionPredictor`, the prediction API
* :mod:`.training` -- the training loop behind ``hmp train``
* :mod:`.distributed` -- torchrun / DistributedDataParallel support

Submodules are imported lazily so that ``import hmp_ros.model`` stays cheap.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    'MotionNetwork': '.network', 'NetworkConfig': '.network',
    'Normalization': '.normalization',
    'motion_loss': '.loss', 'frame_losses': '.loss',
    'CheckpointError': '.checkpoint', 'ModelSpec': '.checkpoint',
    'load_checkpoint': '.checkpoint', 'save_checkpoint': '.checkpoint',
    'MotionPredictor': '.predictor',
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
