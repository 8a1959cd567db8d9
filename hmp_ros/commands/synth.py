"""``hmp synth``: a procedural motion of the default human as a bag."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..cli import CommandError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--out', type=Path, required=True, help='output bag (.mcap or .db3)')
    parser.add_argument('--seconds', type=float, default=20.0, help='duration (default 20)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--rate', type=float, default=30.0, help='rate in Hz (default 30)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default=None,
                        help='storage plugin (default: from the suffix, else mcap)')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')


def run(args: argparse.Namespace) -> int:
    from ..bag_io import write_human_bag
    from ..kinematics import HumanModel
    from ..synth import synthesize_stamped

    if not (0 < args.seconds < math.inf and 0 < args.rate < math.inf):
        raise CommandError(f'--seconds and --rate must be positive numbers, got '
                           f'{args.seconds:g} and {args.rate:g}')
    stamps, states = synthesize_stamped(args.seconds, args.seed, args.rate)
    try:
        path = write_human_bag(args.out, stamps, states, HumanModel.default().to_urdf(),
                               args.storage, overwrite=args.overwrite)
    except FileExistsError:
        raise CommandError(f'{args.out} exists; pass --overwrite to replace it') from None
    except (OSError, ValueError) as exc:
        message = str(exc) if str(args.out) in str(exc) else f'{args.out}: {exc}'
        raise CommandError(message) from exc
    print(f'wrote {path}: {len(states)} states, {args.seconds:g} s at {args.rate:g} Hz')
    return 0
