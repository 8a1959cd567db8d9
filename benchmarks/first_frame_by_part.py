#!/usr/bin/env python3
"""Where the first predicted frame's error comes from: base, base rotation, joints.

    .venv/bin/python benchmarks/first_frame_by_part.py --out docs/results/first_frame/shipped
    .venv/bin/python benchmarks/first_frame_by_part.py --style elderly \\
        --model runs/loso/fullskip8000/elderly.last.safetensors --out DIR

Issue 10 asks the network to be no worse than constant velocity on the first
predicted frame. The forecast scores key-point positions, where a base
error moves all nine key points at once. This script splits the 66-D state
error of the first frames into the base position (horizontal and vertical,
metres), the base rotation and the 20 joints (the Euclidean norm of their
exp-map errors, radians), for the network and constant velocity on the same
clean windows, and reports the mean *signed* vertical base error by frame (a
drift of the pelvis height). Windows as the forecast: 30 observed frames,
every 10 frames; by default the test split, with ``--style`` the
training-split clips of one style (a leave-one-style-out fold's).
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
from hmp_ros.model.history_start import STARTS, start_named  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402

FRAMES = (1, 2, 3, 8, 15, 30)       # predicted frames reported for the vertical drift
PARTS = {'base_horizontal_m': slice(0, 2), 'base_vertical_m': slice(2, 3),
         'base_rotation_rad': slice(3, 6), 'joints_rad': slice(6, 66)}


def by_part(predicted: np.ndarray, truth: np.ndarray) -> dict:
    """Mean over windows of each part's error norm on the first predicted frame."""
    return {name: float(np.linalg.norm(predicted[:, 0, sl] - truth[:, 0, sl], axis=-1).mean())
            for name, sl in PARTS.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--model', type=Path, default=models_path('hmp_default.safetensors'))
    parser.add_argument('--style', default=None,
                        help="score this style's training-split clips (a held-out fold's style)")
    parser.add_argument('--start', choices=sorted(STARTS), default='history',
                        help="how the prediction starts (hmp_ros.model.history_start; default history)")
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        motions = dataset.scoring_motions([args.data], args.style, progress=False)
    except dataset.DataError as error:
        parser.error(str(error))
    predictor = MotionPredictor.from_checkpoint(args.model, start=start_named(args.start))
    observed, horizon = predictor.observed, max(FRAMES)
    windows = dataset.make_windows(motions, observed, horizon, stride=10, dtype=np.float64)
    history, truth = windows[:, :observed], windows[:, observed:]
    network = np.concatenate([predictor.predict(history[i:i + 512], horizon).double().numpy()
                              for i in range(0, len(history), 512)])
    steps = np.arange(1, horizon + 1)[None, :, None]
    constant = history[:, -1:] + steps * (history[:, -1:] - history[:, -2:-1])
    net_parts, cv_parts = by_part(network, truth), by_part(constant, truth)
    drift = (network[:, :, 2] - truth[:, :, 2]).mean(axis=0)
    report = {'model': str(args.model), 'style': args.style or 'test split', 'start': args.start,
              'windows': int(len(windows)),
              'first_frame': {name: {'network': net_parts[name], 'constant_velocity': cv_parts[name],
                                     'ratio': net_parts[name] / cv_parts[name]}
                              for name in PARTS},
              'vertical_drift_m': {str(f): float(drift[f - 1]) for f in FRAMES}}
    print(f"{report['style']}, {len(windows)} windows, {args.model}, start: {args.start}")
    for name, row in report['first_frame'].items():
        print(f"  first frame {name:18s} network {row['network']:.5f}  constant velocity "
              f"{row['constant_velocity']:.5f}  ratio {row['ratio']:.2f}")
    print('  mean vertical base error [mm] at frames ' + ', '.join(map(str, FRAMES)) + ': '
          + ' '.join(f'{1000 * drift[f - 1]:+.1f}' for f in FRAMES))
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'first_frame.json').write_text(json.dumps(report, indent=1) + '\n')
        print(f'wrote {args.out / "first_frame.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
