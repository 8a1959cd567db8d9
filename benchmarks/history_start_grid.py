#!/usr/bin/env python3
"""How the prediction's start is picked: a grid of HistoryStart settings on the LOSO folds.

    .venv/bin/python benchmarks/history_start_grid.py --folds runs/loso/pw30_8000 \\
        --out docs/results/history_start

Each leave-one-style-out fold's last checkpoint (trained without its style)
forecasts its style's training-split clips (30 observed frames, every 10
frames) with every setting of :class:`hmp_ros.model.history_start.HistoryStart`
in the grid, beside both baselines and the network's own start. Reported per
setting: the mean over the folds of network / zero velocity at 1 s, whether
every fold is below constant velocity at every horizon, and the largest
ratio to constant velocity (first frame, and any horizon). The rule the
shipped default was picked by: the lowest mean among the settings below
constant velocity everywhere. The test split is never read.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros import dataset  # noqa: E402
from hmp_ros.evaluation import baselines  # noqa: E402
from hmp_ros.evaluation.forecast import run_forecast  # noqa: E402
from hmp_ros.evaluation.methods import network_forecaster  # noqa: E402
from hmp_ros.model.history_start import NETWORK_START, HistoryStart  # noqa: E402

HORIZONS_MS = (33.3, 66.7, 100, 125, 250, 375, 500, 625, 750, 875, 1000)


def label(start: HistoryStart) -> str:
    if not start.enabled:
        return 'network'
    gate = 'gated' if start.clean_jitter is not None else 'ungated'
    return (f'a{start.acceleration_gain:g} b{start.network_gain:g} r{start.residual_decay:g} '
            f'{start.parts} {gate}')


def floats(text: str):
    return [float(v) for v in text.split(',')]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--folds', type=Path, default=ROOT / 'runs/loso/pw30_8000',
                        help='directory of <style>.last.safetensors fold checkpoints')
    parser.add_argument('--acceleration-gain', type=floats, default=[0.5])
    parser.add_argument('--network-gain', type=floats, default=[0.0, 0.5])
    parser.add_argument('--residual-decay', type=floats, default=[0.3, 0.45, 0.6])
    parser.add_argument('--parts', default='all,base')
    parser.add_argument('--ungated', action='store_true', help='also every setting without the gate')
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    folds = sorted(args.folds.glob('*.last.safetensors'))
    if not folds:
        parser.error(f'{args.folds}: no <style>.last.safetensors checkpoints')
    gates = [(0.008, 0.02)] + ([(None, None)] if args.ungated else [])
    starts = [NETWORK_START] + [
        HistoryStart(a, b, r, parts, clean, noisy)
        for a, b, r, parts, (clean, noisy) in itertools.product(
            args.acceleration_gain, args.network_gain, args.residual_decay,
            args.parts.split(','), gates)]
    table = {label(s): {} for s in starts}
    for path in folds:
        style = path.name.split('.')[0]
        motions = dataset.scoring_motions([args.data], style, progress=False)
        methods = {'zero_velocity': baselines.zero_velocity,
                   'constant_velocity': baselines.constant_velocity}
        methods.update({label(s): network_forecaster(path, start=s) for s in starts})
        result = run_forecast(motions, methods, horizons_ms=HORIZONS_MS)
        body = {k: np.asarray(v['body']) for k, v in result['methods'].items()}
        for s in starts:
            b = body[label(s)]
            table[label(s)][style] = {'over_constant_velocity': (b / body['constant_velocity']).tolist(),
                                      'over_zero_velocity_1s': float(b[-1] / body['zero_velocity'][-1])}
        print(f'{style}: {result["n_windows"]} windows', flush=True)
    styles = sorted(table['network'])
    rows = []
    for name, per in table.items():
        ratios = np.array([per[s]['over_constant_velocity'] for s in styles])
        rows.append({'setting': name,
                     'mean_over_zero_velocity_1s': float(np.mean([per[s]['over_zero_velocity_1s']
                                                                  for s in styles])),
                     'below_constant_velocity_everywhere': bool((ratios < 1).all()),
                     'first_frame_max': float(ratios[:, 0].max()),
                     'max_over_constant_velocity': float(ratios.max())})
    rows.sort(key=lambda r: r['mean_over_zero_velocity_1s'])
    lines = ['# Picking the start: HistoryStart settings on the leave-one-style-out folds', '',
             f'`benchmarks/history_start_grid.py --folds {args.folds.relative_to(ROOT) if args.folds.is_relative_to(ROOT) else args.folds}`: '
             f'folds {", ".join(styles)}; horizons {", ".join(f"{h:g}" for h in HORIZONS_MS)} ms.',
             '', '| setting (α, β, ρ, parts, gate) | mean net / zero vel. at 1 s | below const. vel. '
             'everywhere | first frame / const. vel., worst fold | worst ratio to const. vel. |',
             '|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['setting']} | {r['mean_over_zero_velocity_1s']:.4f} | "
                     f"{'yes' if r['below_constant_velocity_everywhere'] else 'no'} | "
                     f"{r['first_frame_max']:.2f} | {r['max_over_constant_velocity']:.2f} |")
    text = '\n'.join(lines) + '\n'
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'README.md').write_text(text)
        (args.out / 'grid.json').write_text(json.dumps(
            {'folds': str(args.folds), 'horizons_ms': list(HORIZONS_MS), 'rows': rows,
             'per_fold': table}, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
