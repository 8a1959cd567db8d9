"""Training beyond one process: ``torchrun`` + DistributedDataParallel.

Launch exactly like a single run, under ``torchrun``::

    torchrun --nproc_per_node 4 -m hmp_ros.cli train --data ... --out model.safetensors
    torchrun --nnodes 2 --node_rank R --master_addr HOST --nproc_per_node 8 -m hmp_ros.cli train ...

``torchrun`` sets ``RANK``, ``LOCAL_RANK``, ``WORLD_SIZE``, ``MASTER_ADDR`` and
``MASTER_PORT``; :func:`setup` then joins the process group with the
``env://`` method, using NCCL when the run is on CUDA (each process on GPU
``LOCAL_RANK``) and gloo on CPUs. Each process gets its own shard of the
training windows (:class:`torch.utils.data.DistributedSampler`, reshuffled
every epoch), DDP averages the gradients so all replicas stay identical, and
only rank 0 writes checkpoints and shows progress. Without ``WORLD_SIZE > 1``
everything degenerates to a plain single-process run.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn


def resolve_device(request: str, local_rank: int = 0) -> torch.device:
    """'auto' | 'cpu' | 'cuda' | 'cuda:N' -> a device (ValueError if unavailable)."""
    if request == 'auto':
        request = 'cuda' if torch.cuda.is_available() else 'cpu'
    if request == 'cpu':
        return torch.device('cpu')
    if request.startswith('cuda'):
        if not torch.cuda.is_available():
            raise ValueError('CUDA was requested but no CUDA device is available')
        if request == 'cuda':
            return torch.device('cuda', local_rank % torch.cuda.device_count())
        return torch.device(request)
    raise ValueError(f"device must be 'auto', 'cpu' or 'cuda[:N]', not {request!r}")


@dataclass
class DistributedContext:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device('cpu')
    owns_group: bool = False

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def wrap(self, model: nn.Module) -> nn.Module:
        if not self.enabled:
            return model
        from torch.nn.parallel import DistributedDataParallel
        if self.device.type == 'cuda':
            return DistributedDataParallel(model, device_ids=[self.device.index],
                                           output_device=self.device.index)
        return DistributedDataParallel(model)

    def all_reduce_sum(self, tensor: torch.Tensor) -> torch.Tensor:
        if self.enabled:
            tensor = tensor.to(self.device)
            dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
        return tensor

    def any(self, flag: bool) -> bool:
        """True on every rank when ``flag`` is true on any rank."""
        if not self.enabled:
            return bool(flag)
        t = torch.tensor([1.0 if flag else 0.0], device=self.device)
        dist.all_reduce(t, op=dist.ReduceOp.MAX)
        return bool(t.item() > 0)

    def broadcast(self, tensor: torch.Tensor) -> torch.Tensor:
        """Rank 0's ``tensor`` on every rank."""
        if self.enabled:
            tensor = tensor.to(self.device).contiguous()
            dist.broadcast(tensor, src=0)
        return tensor

    def barrier(self) -> None:
        if self.enabled:
            if self.device.type == 'cuda':
                dist.barrier(device_ids=[self.device.index])
            else:
                dist.barrier()

    def close(self) -> None:
        if self.owns_group and dist.is_initialized():
            dist.destroy_process_group()
            self.owns_group = False


def setup(device: str = 'auto') -> DistributedContext:
    """The context of this process, joining the process group under torchrun."""
    world_size = int(os.environ.get('WORLD_SIZE', '1'))
    rank = int(os.environ.get('RANK', '0'))
    local_rank = int(os.environ.get('LOCAL_RANK', '0'))
    resolved = resolve_device(device, local_rank)
    if world_size <= 1:
        return DistributedContext(0, 1, 0, resolved, False)
    owns = False
    if not dist.is_initialized():
        if resolved.type == 'cuda':
            torch.cuda.set_device(resolved)
        backend = 'nccl' if resolved.type == 'cuda' else 'gloo'
        dist.init_process_group(backend=backend, init_method='env://',
                                rank=rank, world_size=world_size)
        owns = True
    return DistributedContext(dist.get_rank(), dist.get_world_size(), local_rank, resolved, owns)
