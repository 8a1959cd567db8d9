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
    import math

    from ..safe_io import one_line

    if args.rate is not None and not (args.rate > 0 and math.isfinite(args.rate)):
        raise CommandError(f'--rate must be a positive number of Hz, got {args.rate:g}')
    if not args.input.exists():
        raise CommandError(f'{args.input}: no such file or directory')
    if args.input.is_dir():
        if args.out.exists() and not args.out.is_dir():
            raise CommandError(f'{args.out}: exists and is not a directory (a directory '
                               'input needs a directory --out)')
        jobs: List[Tuple[Path, Path]] = [
            (bvh, args.out / (bvh.stem + _SUFFIX[args.storage]))
            for bvh in sorted(args.input.rglob('*.bvh'))]
        if not jobs:
            raise CommandError(f'{args.input}: no .bvh files found')
    else:
        jobs = [(args.input, _bag_path(args.out, args.storage))]

    iterator = jobs
    report = lambda line: print(line, file=sys.stderr)  # noqa: E731
    if len(jobs) > 1:
        from tqdm import tqdm
        iterator = tqdm(jobs, desc='converting', unit='file', file=sys.stderr)
        # Around the progress bar, so that each error stays one whole line.
        report = lambda line: tqdm.write(line, file=sys.stderr)  # noqa: E731
    # A failed file leaves no bag (write_human_bag is atomic) and, as the run
    # then fails, hmp_ros.cli removes an --out directory left empty.
    failures = 0
    for bvh, bag in iterator:
        try:
            written = convert_file(bvh, bag, args.storage, args.rate, args.overwrite)
        except FileExistsError:
            failures += 1
            report(f'hmp convert: error: {bvh}: {bag} exists; pass --overwrite to replace it')
            continue
        except (ValueError, OSError) as exc:
            failures += 1
            message = one_line(exc)
            message = message if str(bvh) in message else f'{bvh}: {message}'
            report(f'hmp convert: error: {message}')
            continue
        if len(jobs) == 1:
            print(f'wrote {written}')
    if len(jobs) > 1:
        print(f'converted {len(jobs) - failures} of {len(jobs)} files into {args.out}')
    return 1 if failures else 0
