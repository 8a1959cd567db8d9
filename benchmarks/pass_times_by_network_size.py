#!/usr/bin/env python3
"""What one solver pass costs by network size: a goal-only linearisation and a trial rollout.

    .venv/bin/python benchmarks/pass_times_by_network_size.py --sizes 3x256,3x128,2x128 \
        --out docs/results/bench/network_size

Issue 8's goal cycle needs about two exact linearisations for a ``cost_ratio``
of 1.1 (``benchmarks/convergence_per_cycle.py``); with the shipped 3 x 256
network one takes about 25 ms on this CPU. This script measures, side by side
(interleaved, ``benchmarks.timing.compare``) in one process, the two passes a
goal cycle is made of for networks of other sizes: randomly initialised
(seed 0) with the shipped model's normalisation and rate, on the first
reaching window of the test split, as ``convergence_per_cycle.pass_times``
builds them. The time of a pass depends on the size, not on the weights'
values, so no training is needed; whether a smaller network predicts well
enough is for the leave-one-style-out folds to say.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.convergence_per_cycle import pass_times  # noqa: E402
from hmp_ros.bench import data as bench_data  # noqa: E402
from hmp_ros.model.network import parse_size  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402


def parse_sizes(text: str):
    """'3x256,3x128' -> [(3, 256), (3, 128)] (layers, hidden)."""
    return [parse_size(item.strip()) for item in text.split(',')]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--model', type=Path, default=models_path('hmp_default.safetensors'),
                        help='the checkpoint whose normalisation and rate the networks take')
    parser.add_argument('--sizes', default='3x256,3x128,2x128,2x192')
    parser.add_argument('--rounds', type=int, default=2, help='rounds over all sizes (2)')
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    try:
        sizes = parse_sizes(args.sizes)
    except ValueError as error:
        parser.error(str(error))
    if args.rounds < 1:
        parser.error('--rounds must be positive')
    torch.set_num_threads(args.threads)
    shipped = MotionPredictor.from_checkpoint(args.model)
    clip = bench_data.reaching_clips(args.data, 1, shipped.rate)[0]
    config = OptimizationConfig.default()
    predictors = {f'{l}x{h}': MotionPredictor.randomly_initialised(shipped, h, l)
                  for l, h in sizes}
    load_start = os.getloadavg()
    rounds = {name: [] for name in predictors}
    for r in range(args.rounds):       # rounds interleave the sizes against machine drift
        for name, predictor in predictors.items():
            passes = pass_times(predictor, clip, config)
            rounds[name].append(passes)
            print(f'round {r + 1} {name}: linearisation {passes["linearisation"]:.1f} ms, '
                  f'rollout {passes["rollout"]:.1f} ms', flush=True)
    base = next(iter(predictors))
    summary = {}
    for name, found in rounds.items():
        summary[name] = {'linearisation_ms': statistics.median(p['linearisation'] for p in found),
                         'rollout_ms': statistics.median(p['rollout'] for p in found),
                         'parameters': sum(p.numel() for p in predictors[name].network.parameters())}
    for name, row in summary.items():
        row['linearisation_vs_first'] = summary[base]['linearisation_ms'] / row['linearisation_ms']
        print(f"{name:>6}: {row['parameters'] / 1e6:.2f} M parameters, linearisation "
              f"{row['linearisation_ms']:.1f} ms ({row['linearisation_vs_first']:.2f} x faster than "
              f"{base}), rollout {row['rollout_ms']:.1f} ms")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        report = {'sizes': summary, 'rounds': rounds,
                  'settings': {'model': str(args.model), 'threads': args.threads,
                               'clip': clip.name, 'weights': 'random (seed 0)'},
                  'notes': [f'load average at the start {load_start[0]:.2f}, '
                            f'at the end {os.getloadavg()[0]:.2f}']}
        (args.out / 'pass_times.json').write_text(json.dumps(report, indent=2) + '\n')
        print(f'wrote {args.out / "pass_times.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
