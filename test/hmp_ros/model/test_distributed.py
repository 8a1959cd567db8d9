"""torchrun with two CPU processes (gloo): the replicas stay identical."""

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

from hmp_ros.model.checkpoint import load_checkpoint

WORKER = Path(__file__).with_name('ddp_worker.py')


def test_two_cpu_processes_stay_in_sync(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS='1', PYTHONUNBUFFERED='1')
    env.pop('WORLD_SIZE', None)
    cmd = [sys.executable, '-m', 'torch.distributed.run', '--standalone',
           '--nnodes', '1', '--nproc_per_node', '2', str(WORKER), str(tmp_path)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    ranks = [json.loads((tmp_path / f'rank{r}.txt').read_text()) for r in (0, 1)]
    # Same parameters after training on different shards: gradients were averaged.
    assert ranks[0]['digest'] == ranks[1]['digest']
    assert ranks[0]['steps'] == ranks[1]['steps'] > 0
    # Validation numbers are reduced over both ranks, so they agree too.
    val = [[h['val_loss'] for h in r['history']] for r in ranks]
    assert val[0] == val[1] and len(val[0]) >= 2
    # Only rank 0 writes checkpoints; they hold the synchronised weights.
    assert ranks[0]['wrote'] and ranks[1]['wrote'] is None
    last = load_checkpoint(tmp_path / 'ddp.last.safetensors')
    assert last.spec.training['world_size'] == 2
    weights = torch.cat([t.detach().reshape(-1) for t in last.network().parameters()]).double()
    assert abs(float(weights.sum()) - ranks[0]['sum']) < 1e-6
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == '.safetensors') == [
        'ddp.last.safetensors', 'ddp.safetensors']
