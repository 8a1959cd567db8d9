"""``hmp bench``: measure the online core's cycle times, solver quality and limits in one run.

See :mod:`hmp_ros.bench` for what is measured. Prints a table and writes
``OUT/bench.json`` (and the table as ``OUT/bench.txt``). A full run takes
minutes; progress goes to stderr; ``--quick`` is a smoke configuration.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Optional, Tuple

from ..cli import CommandError

REPO_ROOT = Path(__file__).resolve().parents[2]
SHARED_RELATIVE = Path('shared') / 'data' / 'bandai-namco-2'
REACHING_ARCHIVES = ('raise-up-right-hand.tar.xz', 'raise-up-left-hand.tar.xz',
                     'raise-up-both-hands.tar.xz')


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--out', type=Path, required=True, help='directory for bench.json')
    parser.add_argument('--data', type=Path, default=None,
                        help='the shared Bandai-Namco data folder (default: '
                             '../shared/data/bandai-namco-2 if present, else the shipped bags)')
    parser.add_argument('--shipped-bags', action='store_true',
                        help='use the shipped walking bags even when the shared data is present')
    parser.add_argument('--model', type=Path, default=None,
                        help='network checkpoint (default: the shipped model)')
    parser.add_argument('--clips', type=int, default=None,
                        help='reaching clips for the goal cycles and walk clips for the predict '
                             'cycles, evenly spread (default 30; --quick 2)')
    parser.add_argument('--cycles', type=int, default=None,
                        help='cycles per figure, spread over the clips (default 900; --quick 8)')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch threads, set explicitly (default 1)')
    parser.add_argument('--budget', type=float, default=0.025,
                        help='seconds per goal cycle solve (default 0.025)')
    parser.add_argument('--joint-budget', type=float, default=0.08,
                        help='seconds per joint plan (default 0.08)')
    parser.add_argument('--reference-every', type=int, default=None,
                        help='every n-th goal cycle gets an L-BFGS reference (default 5)')
    parser.add_argument('--joint-references', type=int, default=None,
                        help='L-BFGS references per joint clip (default 3)')
    parser.add_argument('--config', type=Path, default=None,
                        help='optimisation parameters YAML (default: config/optimization.yaml)')
    parser.add_argument('--quick', action='store_true',
                        help='few clips and cycles, a capped reference (for tests; not the benchmark)')


def _positive(name: str, value) -> None:
    if value is not None and not value > 0:
        raise CommandError(f'--{name} must be positive, got {value}')


def _default_data() -> Tuple[Optional[Path], str]:
    candidates = []
    if os.environ.get('HMP_SHARED_DATA'):
        candidates.append(Path(os.environ['HMP_SHARED_DATA']))
    candidates += [Path.cwd().parent / SHARED_RELATIVE, REPO_ROOT.parent / SHARED_RELATIVE]
    for path in candidates:
        if any((path / name).exists() for name in REACHING_ARCHIVES):
            return path, ''
    return None, f'no shared data found at {candidates[-1]}'


def _data(args) -> Tuple[Optional[Path], str]:
    if args.shipped_bags:
        if args.data is not None:
            raise CommandError('--data and --shipped-bags exclude each other')
        return None, '--shipped-bags given'
    if args.data is None:
        return _default_data()
    if not args.data.is_dir():
        raise CommandError(f'--data {args.data}: no such directory')
    if not any((args.data / name).exists() for name in REACHING_ARCHIVES):
        raise CommandError(f'--data {args.data}: none of {", ".join(REACHING_ARCHIVES)} found')
    return args.data, ''


def _model(args) -> Path:
    from ..evaluation.methods import default_model_path

    if args.model is not None:
        if not args.model.is_file():
            raise CommandError(f'--model {args.model}: no such checkpoint')
        return args.model
    path = default_model_path()
    if path is None:
        raise CommandError('the shipped model (models/hmp_default.safetensors) is missing; '
                           'pass --model CKPT')
    return path


def _out(path: Path) -> Path:
    if path.exists() and not path.is_dir():
        raise CommandError(f'--out {path}: exists and is not a directory')
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f'--out {path}: cannot create it: {exc.strerror or exc}') from exc
    if not os.access(path, os.W_OK):
        raise CommandError(f'--out {path}: not writable')
    return path


def settings_from_args(args):
    from ..bench import BenchSettings

    for name in ('clips', 'cycles', 'threads', 'reference_every'):
        _positive(name.replace('_', '-'), getattr(args, name))
    for name in ('budget', 'joint_budget'):
        _positive(name.replace('_', '-'), getattr(args, name))
    if args.joint_references is not None and args.joint_references < 0:
        raise CommandError(f'--joint-references must not be negative, got {args.joint_references}')
    model = _model(args)
    data, note = _data(args)
    if args.config is not None:
        from ..optim.config import ConfigError, OptimizationConfig
        try:
            OptimizationConfig.from_yaml(args.config)
        except ConfigError as exc:
            raise CommandError(str(exc)) from None
    values = dict(model=model, data=data, data_note=note, threads=args.threads,
                  budget=args.budget, joint_budget=args.joint_budget, quick=args.quick,
                  config=args.config)
    if args.quick:
        values.update(BenchSettings.quick_defaults())
    for name in ('clips', 'cycles', 'reference_every', 'joint_references'):
        if getattr(args, name) is not None:
            values[name] = getattr(args, name)
    return BenchSettings(**values)


def run(args: argparse.Namespace) -> int:
    from ..bench import BenchError, format_table, run_bench, write_report
    from ..dataset import DataError

    settings = settings_from_args(args)
    out = _out(args.out)
    try:
        report = run_bench(settings)
    except (BenchError, DataError, FileNotFoundError) as exc:
        raise CommandError(str(exc)) from exc
    print(format_table(report))
    for path in write_report(report, out):
        print(f'wrote {path}', file=sys.stderr)
    return 0
