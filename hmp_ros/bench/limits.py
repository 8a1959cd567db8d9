"""How close the decoder rollout runs to this CPU's matrix-vector throughput.

At batch 1 a decoder step is a chain of matrix-vector products, one per
weight matrix of the :class:`~hmp_ros.model.fused_decoder.FusedDecoder`
(per GRU layer the input and the recurrent matrix, 3H x in and 3H x H, and
the output layer, 66 x H). Its FLOPs follow from the weight shapes:

* forward, per recurrent step: 2 x (sum of the matrices' sizes) (one
  multiply and one add per weight); a T-step rollout has T - 1 recurrent
  steps (step 0 feeds the encoder's last velocity);
* backward to delta, per step: one product with each matrix again (the
  transposed one): the same count. The weights are constants, so no weight
  gradients are formed (a training backward would be about 2 x forward);
  the element-wise gate arithmetic (O(H) per step) is not counted.

``achieved`` = those FLOPs / the measured time of one forward + backward
through :class:`~hmp_ros.model.predictor.PreparedRollout` with a delta that
requires grad (batch 1). ``measured`` = the FLOP rate of a loop that streams
the same matrices in the same order, as bare products of a vector with each
(``x @ W^T`` on the decoder's pre-transposed layout, and ``torch.mv``; the
faster counts). ``limit_fraction`` = achieved / measured.
"""

from __future__ import annotations

import time
from typing import Dict, List, Sequence

import numpy as np
import torch

from ..model.fused_decoder import FusedDecoder
from ..model.predictor import MotionPredictor
from ..skeleton import STATE_DIM


def step_matrices(decoder: FusedDecoder) -> List[torch.Tensor]:
    """The weight matrices one decoder step multiplies by, in order (out x in)."""
    matrices = []
    for i in range(decoder.layers):
        matrices += [decoder.w_ih[i], decoder.w_hh[i]]
    return matrices + [decoder.w_out]


def step_weights(decoder: FusedDecoder) -> int:
    return int(sum(m.numel() for m in step_matrices(decoder)))


def rollout_flops(decoder: FusedDecoder, horizon: int) -> Dict[str, float]:
    """FLOPs of one ``horizon``-step rollout, forward and backward (see the module doc)."""
    steps = horizon - 1
    forward = 2.0 * step_weights(decoder) * steps
    return {'steps': steps, 'weights_per_step': step_weights(decoder), 'forward': forward,
            'backward': forward, 'total': 2 * forward,
            'total_if_backward_2x': 3 * forward}


def _median_time(fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def rollout_time(predictor: MotionPredictor, history: np.ndarray, horizon: int,
                 repeats: int) -> float:
    """Median seconds of one forward + backward rollout (batch 1, delta requires grad)."""
    rollout = predictor.prepare(history)
    generator = torch.Generator().manual_seed(0)
    weights = torch.randn(1, horizon, STATE_DIM, generator=generator, dtype=predictor.dtype)
    delta = torch.zeros(1, horizon, STATE_DIM, dtype=predictor.dtype, requires_grad=True)

    def once():
        delta.grad = None
        (rollout(delta) * weights).sum().backward()

    return _median_time(once, repeats)


def matvec_rate(matrices: Sequence[torch.Tensor], steps: int, repeats: int,
                batch: int = 1) -> Dict[str, float]:
    """FLOP/s of streaming ``matrices`` (out x in) in turn, ``steps`` times, as
    vector (batch rows) products: ``x @ W^T`` with W^T stored row-major, and ``mv``."""
    generator = torch.Generator().manual_seed(1)
    dtype = matrices[0].dtype
    transposed = [m.t().contiguous() for m in matrices]
    inputs = [torch.randn(batch, m.shape[1], generator=generator, dtype=dtype) for m in matrices]
    vectors = [x[0].contiguous() for x in inputs]
    flops = 2.0 * sum(m.numel() for m in matrices) * steps * batch

    def rowmajor():
        for _ in range(steps):
            for x, w in zip(inputs, transposed):
                torch.mm(x, w)

    def mv():
        for _ in range(steps):
            for v, w in zip(vectors, matrices):
                torch.mv(w, v)

    out = {'x_at_wt': flops / _median_time(rowmajor, repeats)}
    if batch == 1:
        out['mv'] = flops / _median_time(mv, repeats)
    return out


def limit_fraction(predictor: MotionPredictor, history: np.ndarray, horizon: int = 30,
                   repeats: int = 20) -> Dict[str, float]:
    decoder = predictor.decoder
    flops = rollout_flops(decoder, horizon)
    seconds = rollout_time(predictor, history, horizon, repeats)
    rates = matvec_rate(step_matrices(decoder), flops['steps'], repeats)
    batched = matvec_rate(step_matrices(decoder), flops['steps'], max(3, repeats // 2), batch=8)
    measured = max(rates.values())
    achieved = flops['total'] / seconds
    return {'limit_fraction': achieved / measured,
            'achieved_gflops': achieved / 1e9, 'measured_gflops': measured / 1e9,
            'measured_gflops_by_kernel': {k: v / 1e9 for k, v in rates.items()},
            'measured_gflops_batch8': batched['x_at_wt'] / 1e9,
            'rollout_ms': seconds * 1e3,
            'floor_ms': flops['total'] / measured * 1e3,
            'flops': flops, 'horizon': horizon, 'repeats': repeats,
            'dtype': str(predictor.dtype).replace('torch.', '')}
