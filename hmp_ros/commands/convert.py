"""``hmp convert``: BVH motion capture -> rosbag2 bags of the 66-D human state."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import List, Tuple

from ..cli import CommandError

_SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('input', type=Path, help='a .bvh file, or a directory of them')
    parser.add_argument('--out', type=Path, required=True,
                        help='output bag (for a directory input: a directory of bags)')
    parser.add_argument('--storage', choices=sorted(_SUFFIX), default='mcap',
                        help='rosbag2 storage plugin (default: mcap)')
    parser.add_argument('--rate', type=float, default=None,
                        help='resample to this rate in Hz (default: the capture rate)')
    parser.add_argument('--overwrite', action='store_true', help='replace existing bags')


def convert_file(bvh: Path, out: Path, storage: str, rate, overwrite: bool) -> Path:
    """Convert one file; raises ValueError/OSError (naming the file) on bad input."""
    from ..bag_io import write_human_bag
    from ..bvh import read_bvh
    from ..retarget import resample, retarget

    result = retarget(read_bvh(bvh), subject=bvh.stem)
    states, times = result.states, result.times
    if rate is not None and abs(rate - result.rate) > 1e-6:
        states, times = resample(states, times, rate)
    stamps = (times * 1e9).round().astype('int64')
    return write_human_bag(out, stamps, states, result.model.to_urdf(), storage,
                           overwrite=overwrite)


def _bag_path(out: Path, storage: str) -> Path:
    # A single-file bag keeps the storage's suffix; sqlite3 and mcap both do.
    return out if out.suffix in _SUFFIX.values() else out.with_name(out.name + _SUFFIX[storage])


def run(args: argparse.Namespace) -> int:
    if args.rate is not None and not args.rate > 0:
        raise CommandError('--rate must be positive')
    if not args.input.exists():
        raise CommandError(f'{args.input}: no such file or directory')
    if args.input.is_dir():
        jobs: List[Tuple[Path, Path]] = [
            (bvh, args.out / (bvh.stem + _SUFFIX[args.storage]))
            for bvh in sorted(args.input.rglob('*.bvh'))]
        if not jobs:
            raise CommandError(f'{args.input}: no .bvh files found')
    else:
        jobs = [(args.input, _bag_path(args.out, args.storage))]

    iterator = jobs
    if len(jobs) > 1:
        from tqdm import tqdm
        iterator = tqdm(jobs, desc='converting', unit='file', file=sys.stderr)
    failures = 0
    for bvh, bag in iterator:
        try:
            written = convert_file(bvh, bag, args.storage, args.rate, args.overwrite)
        except (ValueError, OSError) as exc:
            failures += 1
            message = str(exc) if str(bvh) in str(exc) else f'{bvh}: {exc}'
            print(f'hmp convert: error: {message}', file=sys.stderr)
            continue
        if len(jobs) == 1:
            print(f'wrote {written}')
    if len(jobs) > 1:
        print(f'converted {len(jobs) - failures} of {len(jobs)} files into {args.out}')
    return 1 if failures else 0
