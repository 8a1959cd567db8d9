#!/usr/bin/env python3
"""The forecast with the observed second clean and with sensor noise on it.

    .venv/bin/python benchmarks/forecast_with_sensor_noise.py --out docs/results/forecast_noise
    .venv/bin/python benchmarks/forecast_with_sensor_noise.py --style elderly \\
        --model runs/loso/fullskip8000/elderly.last.safetensors     # a held-out style

Motion capture is clean; a tracker on a robot is not. Each method (the
network and both baselines) gets the same observed histories with the same
Gaussian noise added (the training augmentation's sigmas, 2 mm on the base
and 0.005 rad on every rotation, times each ``--scales`` entry, one seeded
draw per scale), and is scored against the clean future. The first
predicted frame and the constant-velocity baseline are the ones the noise
hits hardest: a velocity from two noisy frames. ``network`` starts from the
history (the default, :mod:`hmp_ros.model.history_start`), which reads the
last observed acceleration; ``network_own_start`` is the same network started
from its own first step, side by side.

By default the test split (the model card's forecast windows); with
``--style S`` the training-split clips of style S, to score a leave-one-style-out
fold on the style it never saw.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros import dataset  # noqa: E402
from hmp_ros.evaluation.forecast import run_forecast  # noqa: E402
from hmp_ros.evaluation.methods import forecasters, network_forecaster  # noqa: E402
from hmp_ros.model.augmentation import input_noise  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402

HORIZONS_MS = (33.3, 125, 250, 500, 1000)


def with_noise(forecast, scale: float, seed: int):
    """``forecast`` given its observed histories plus the seeded noise (the same
    for every method: the draw depends on the scale and the histories' shape)."""
    def noisy(observed: np.ndarray, horizon: int) -> np.ndarray:
        if scale == 0:
            return forecast(observed, horizon)
        rng = np.random.default_rng([seed, int(round(scale * 1000))])
        return forecast(observed + input_noise(observed.shape, rng, scale), horizon)
    return noisy


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--model', type=Path, default=models_path('hmp_default.safetensors'))
    parser.add_argument('--style', default=None,
                        help="score this style's training-split clips (a held-out fold's style)")
    parser.add_argument('--scales', default='0,0.5,1,2',
                        help='noise sizes, times the training sigmas (0,0.5,1,2)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    try:
        scales = [float(s) for s in args.scales.split(',') if s.strip()]
    except ValueError:
        parser.error(f'--scales: expected numbers, got {args.scales!r}')
    if not scales or any(not np.isfinite(s) or s < 0 for s in scales):
        parser.error('--scales must be non-negative numbers')
    if not args.model.exists():
        parser.error(f'{args.model}: no such checkpoint')
    torch.set_num_threads(args.threads)

    try:
        motions = dataset.scoring_motions([args.data], args.style)
    except dataset.DataError as error:
        parser.error(str(error))
    methods = forecasters(args.model)
    # Side by side: the same network started from its own first step.
    methods['network_own_start'] = network_forecaster(args.model, start='network')
    rows = {}
    for scale in scales:
        noisy = {name: with_noise(f, scale, args.seed) for name, f in methods.items()}
        result = run_forecast(motions, noisy, horizons_ms=HORIZONS_MS)
        body = {name: np.asarray(m['body']) for name, m in result['methods'].items()}
        rows[scale] = {
            'windows': result['n_windows'],
            'body_m': {name: b.tolist() for name, b in body.items()},
            'network_over_constant_velocity': (body['network'] / body['constant_velocity']).tolist(),
            'network_over_zero_velocity': (body['network'] / body['zero_velocity']).tolist(),
            'network_own_start_over_constant_velocity':
                (body['network_own_start'] / body['constant_velocity']).tolist(),
        }
        print(f'noise x {scale:g}: {result["n_windows"]} windows, network / constant velocity '
              + ', '.join(f'{r:.2f}' for r in rows[scale]['network_over_constant_velocity']),
              flush=True)

    head = ' | '.join(f'{h:g} ms' for h in HORIZONS_MS)
    lines = [f'# Forecast with sensor noise on the observed second',
             '',
             f'`benchmarks/forecast_with_sensor_noise.py --model {args.model.name}'
             + (f' --style {args.style}' if args.style else '') + f' --scales {args.scales}`: '
             + (f"style {args.style}'s training-split clips" if args.style else 'the test split')
             + f', {rows[scales[0]]["windows"]} windows; body error (sum of the 9 key points, m) '
             'against the clean future.',
             '',
             f'| noise | method | {head} |',
             '|---|---|' + '---|' * len(HORIZONS_MS)]
    for scale, row in rows.items():
        for name, values in row['body_m'].items():
            lines.append(f'| x {scale:g} | {name} | ' + ' | '.join(f'{v:.3f}' for v in values) + ' |')
        lines.append(f'| x {scale:g} | **network / const. vel.** | '
                     + ' | '.join(f'{v:.2f}' for v in row['network_over_constant_velocity']) + ' |')
        lines.append(f'| x {scale:g} | network_own_start / const. vel. | '
                     + ' | '.join(f'{v:.2f}' for v in row['network_own_start_over_constant_velocity'])
                     + ' |')
    text = '\n'.join(lines) + '\n'
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'README.md').write_text(text)
        (args.out / 'forecast_noise.json').write_text(json.dumps(
            {'model': str(args.model), 'style': args.style, 'horizons_ms': list(HORIZONS_MS),
             'seed': args.seed, 'scales': {f'{k:g}': v for k, v in rows.items()}}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
