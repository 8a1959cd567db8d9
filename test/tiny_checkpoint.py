"""A small real motion network saved with the project's checkpoint API.

For tests that need a model but not an accurate one (nodes, the online
core, the experiment protocol): built from the given windows' statistics,
seeded, written as safetensors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import torch

from hmp_ros.model.checkpoint import ModelSpec, save_checkpoint
from hmp_ros.model.network import MotionNetwork, NetworkConfig
from hmp_ros.model.normalization import Normalization


def strided_windows(expmap: np.ndarray, stride: int, length: int = 60) -> np.ndarray:
    """(W, length, 66) windows of one exp-map sequence, every ``stride`` frames."""
    return np.stack([expmap[i:i + length] for i in range(0, len(expmap) - length, stride)])


def save_tiny_checkpoint(path: Path, windows: np.ndarray, seed: int, hidden: int = 16,
                         layers: int = 2, out_std: Optional[float] = 0.3,
                         rate: float = 30.0) -> Path:
    torch.manual_seed(seed)
    net = MotionNetwork(NetworkConfig(hidden=hidden, layers=layers),
                        Normalization.from_windows(windows))
    if out_std is not None:
        # Larger than the near-zero initialisation: an output that depends on the input.
        torch.nn.init.normal_(net.out.weight, std=out_std)
    spec = ModelSpec(net.config, net.normalization, rate=rate, observed=30, predicted=30)
    return save_checkpoint(path, net, spec)
