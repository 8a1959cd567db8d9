#!/usr/bin/env python3
"""The online cycle's rotation conversions: numpy twins against the tensor code, side by side.

    .venv/bin/python benchmarks/state_conversions.py [--people 8]

A prediction cycle for ``people`` people converts their 30-frame URDF
histories to exp-maps, canonicalises them for the network, and converts the
predictions back (:mod:`hmp_ros.state`, :mod:`hmp_ros.model.continuity`).
numpy inputs take numpy twins of the rotation formulas
(:mod:`hmp_ros.rotations`); this times each conversion both ways, interleaved,
on the shipped walking bags, and checks they agree.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.timing import compare  # noqa: E402
from hmp_ros import rotations  # noqa: E402
from hmp_ros.bench import data as bench_data  # noqa: E402
from hmp_ros.skeleton import NUM_ROTATIONS  # noqa: E402

CONVERSIONS = {
    'euler -> exp-map (histories)': rotations.euler_xyz_to_expmap,
    'exp-map -> euler (predictions)': rotations.expmap_to_euler_xyz,
    'exp-map -> quaternion': rotations.expmap_to_quat,
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--people', type=int, default=8)
    parser.add_argument('--frames', type=int, default=30)
    parser.add_argument('--repeats', type=int, default=41)
    args = parser.parse_args(argv)
    if args.people < 1 or args.frames < 1:
        parser.error('--people and --frames must be positive')
    torch.set_num_threads(1)
    clip = bench_data.shipped_clips(1)[0]
    starts = np.linspace(0, len(clip) - args.frames, args.people).astype(int)
    histories = np.stack([clip.states[s:s + args.frames] for s in starts])
    angles = histories[..., 3:].reshape(args.people, args.frames, NUM_ROTATIONS, 3)
    print(f'{args.people} people x {args.frames} frames x {NUM_ROTATIONS} rotations, '
          f'1 torch thread, medians of {args.repeats} interleaved calls')
    for name, fn in CONVERSIONS.items():
        tensor = torch.from_numpy(angles)
        agree = np.abs(fn(angles) - fn(tensor).numpy()).max()
        medians = compare({'numpy': lambda: fn(angles), 'torch': lambda: fn(tensor)}, args.repeats)
        print(f'  {name:<32} numpy {medians["numpy"] * 1e3:6.2f} ms, torch '
              f'{medians["torch"] * 1e3:6.2f} ms: {medians["torch"] / medians["numpy"]:4.1f}x '
              f'(largest difference {agree:.1e})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
