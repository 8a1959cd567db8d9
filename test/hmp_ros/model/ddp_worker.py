"""One process of the DDP test (launched by torchrun from test_distributed.py).

Trains a tiny network for a few steps on synthetic windows that differ per
rank's shard, then writes a digest of its parameters to ``OUT/rank<R>.txt``.
"""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from hmp_ros.model import distributed  # noqa: E402
from hmp_ros.model.training import TrainConfig, prepare_windows, train  # noqa: E402


def windows(n, length, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(length) / 30.0
    out = np.zeros((n, length, 66))
    for i in range(n):
        out[i, :, 0] = rng.uniform(0.5, 1.5) * t
        out[i, :, 5] = rng.uniform(-3, 3)
        out[i, :, 6:] = rng.uniform(0.05, 0.3, 60) * np.sin(
            2 * np.pi * rng.uniform(0.5, 1.5, 60) * t[:, None] + rng.uniform(0, 6, 60))
    return out.astype(np.float32)


def main():
    out = Path(sys.argv[1])
    torch.set_num_threads(1)
    ctx = distributed.setup('cpu')
    assert ctx.world_size == 2, ctx
    config = TrainConfig(out=out / 'ddp.safetensors', hidden=8, layers=2, epochs=2, batch=4,
                         lr=1e-2, seed=5, observed=10, predicted=6, val_every=3,
                         progress=False)
    data = prepare_windows(windows(24, 16, 0))
    val = prepare_windows(windows(6, 16, 1))
    torch.manual_seed(config.seed)
    result = train(config, data, val, ctx)
    params = torch.cat([p.detach().reshape(-1) for p in result.network.parameters()])
    digest = hashlib.sha256(params.double().numpy().tobytes()).hexdigest()
    (out / f'rank{ctx.rank}.txt').write_text(json.dumps({
        'digest': digest, 'steps': result.steps, 'sum': float(params.double().sum()),
        'history': result.history, 'wrote': str(result.best_path) if result.best_path else None,
    }))
    ctx.close()


if __name__ == '__main__':
    main()
