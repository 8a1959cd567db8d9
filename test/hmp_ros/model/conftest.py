"""Fixtures of the motion-network tests: synthetic motions and real clips."""

from __future__ import annotations

import tarfile
from pathlib import Path

import numpy as np
import pytest
import torch

import shared_data


def smooth_motion(frames: int, rng: np.random.Generator, rate: float = 30.0) -> np.ndarray:
    """(frames, 66) smooth exp-map states: a walk along a curve, swinging joints."""
    t = np.arange(frames) / rate
    turn = rng.uniform(-0.6, 0.6)
    heading = rng.uniform(-np.pi, np.pi) + turn * t
    speed = rng.uniform(0.5, 1.5)
    states = np.zeros((frames, 66))
    dt = 1.0 / rate
    states[:, 0] = np.cumsum(speed * np.cos(heading) * dt)
    states[:, 1] = np.cumsum(speed * np.sin(heading) * dt)
    states[:, 2] = 0.9 + 0.02 * np.sin(2 * np.pi * 1.8 * t)
    states[:, 5] = heading
    freq = rng.uniform(0.5, 1.5, size=60)
    phase = rng.uniform(0, 2 * np.pi, size=60)
    amp = rng.uniform(0.05, 0.4, size=60)
    states[:, 6:] = amp * np.sin(2 * np.pi * freq * t[:, None] + phase)
    return states


@pytest.fixture
def make_windows():
    """``make_windows(n, length, seed)`` -> (n, length, 66) float32 exp-map windows."""
    def make(n: int = 16, length: int = 60, seed: int = 0) -> np.ndarray:
        rng = np.random.default_rng(seed)
        return np.stack([smooth_motion(length, rng) for _ in range(n)]).astype(np.float32)
    return make


@pytest.fixture
def tiny_network():
    """A small random network (float64) with statistics of synthetic data."""
    from hmp_ros.model import MotionNetwork, NetworkConfig, Normalization

    def make(hidden: int = 16, layers: int = 2, velocity_skip: bool = False, seed: int = 0,
             noise_level_input: bool = False):
        rng = np.random.default_rng(seed)
        windows = np.stack([smooth_motion(60, rng) for _ in range(8)])
        torch.manual_seed(seed)
        net = MotionNetwork(NetworkConfig(hidden, layers, velocity_skip, noise_level_input),
                            Normalization.from_windows(windows))
        # Larger output weights than the near-zero initialisation, so that the
        # network output actually depends on its inputs in the tests.
        torch.nn.init.normal_(net.out.weight, std=0.3)
        return net.double()
    return make


@pytest.fixture(scope='session')
def real_clips(tmp_path_factory):
    """Three training-split walk clips of Bandai-Namco-Research-Motiondataset-2."""
    from hmp_ros import dataset

    # Skips without ../shared, fails under CI (see shared_data).
    archive = shared_data.require_shared_data() / 'walk.tar.xz'
    root = tmp_path_factory.mktemp('clips')
    picked = []
    with tarfile.open(archive, 'r:xz') as tar:
        for member in tar:
            name = Path(member.name).name
            if (member.isfile() and name.endswith('.bvh')
                    and not dataset.is_test_file(Path(name).stem)):
                target = root / name
                with tar.extractfile(member) as src:
                    target.write_bytes(src.read())
                picked.append(target)
                if len(picked) == 3:
                    break
    return dataset.load_motions(picked, cache_dir=root / 'cache', progress=False)
