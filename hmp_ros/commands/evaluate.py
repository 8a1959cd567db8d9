"""``hmp evaluate``: run one of the paper's experiments and write a report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cli import CommandError

EXPERIMENTS = ('forecast', 'reaching', 'obstacle', 'crossing', 'closed_loop')


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--experiment', choices=EXPERIMENTS, default='forecast',
                        help='which experiment (default: forecast)')
    parser.add_argument('--data', nargs='+', type=Path, required=True,
                        help='bags, BVH files, directories or .tar.xz archives')
    parser.add_argument('--model', type=Path, default=None,
                        help='network checkpoint (default: the shipped model, if present)')
    parser.add_argument('--no-model', action='store_true',
                        help='score the baselines only, even if a model is available')
    parser.add_argument('--out', type=Path, required=True, help='directory for report.json and plots')
    parser.add_argument('--split', choices=('test', 'train', 'all'), default='test',
                        help='which files of the data are scored (default: test)')
    parser.add_argument('--stride', type=int, default=10,
                        help='frames between forecast windows (default 10)')
    parser.add_argument('--max-windows', type=int, default=None,
                        help='score at most this many windows, spread over the files '
                             '(optimising experiments; default: all)')
    parser.add_argument('--cache-dir', type=Path, default=None,
                        help='where converted data and archives are cached')
    parser.add_argument('--config', type=Path, default=None,
                        help='optimisation parameters YAML (default: config/optimization.yaml)')


def _checkpoint(args) -> Path | None:
    from ..evaluation.methods import default_model_path

    if args.no_model:
        return None
    if args.model is not None:
        if not args.model.exists():
            raise CommandError(f'{args.model}: no such checkpoint')
        return args.model
    return default_model_path()


def _closed_loop(args, motions, checkpoint) -> int:
    import json

    from ..evaluation.closed_loop import format_closed_loop, run_experiment
    from ..evaluation.experiments import _default_config
    from ..optim.config import OptimizationConfig

    if checkpoint is None:
        raise CommandError('the closed_loop experiment needs a network: pass --model CKPT')
    config = OptimizationConfig.from_yaml(args.config) if args.config else _default_config()
    report = run_experiment(motions, checkpoint, config, max_windows=args.max_windows,
                            out_dir=args.out)
    report['split'] = args.split
    report['model'] = str(checkpoint)
    print(format_closed_loop(report))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / 'report.json'
    path.write_text(json.dumps(report, indent=2) + '\n')
    print(f'wrote {path}', file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    from ..dataset import DataError, load_motions
    from ..evaluation.report import format_table, write_report

    if args.stride < 1:
        raise CommandError('--stride must be at least 1')
    try:
        motions = load_motions(args.data, cache_dir=args.cache_dir, split=args.split)
    except DataError as exc:
        raise CommandError(str(exc)) from exc
    if not motions:
        raise CommandError(f'no {args.split} files in {" ".join(map(str, args.data))}'
                           + (' (try --split all)' if args.split != 'all' else ''))
    checkpoint = _checkpoint(args)
    print(f'{args.experiment}: {len(motions)} files ({args.split} split)'
          + (f', model {checkpoint}' if checkpoint else ', no model'), file=sys.stderr)
    try:
        if args.experiment == 'closed_loop':
            return _closed_loop(args, motions, checkpoint)
        if args.experiment == 'forecast':
            from ..evaluation.forecast import run_forecast
            from ..evaluation.methods import forecasters
            report = run_forecast(motions, forecasters(checkpoint), stride=args.stride)
        else:
            from ..evaluation import experiments
            report = experiments.run(args.experiment, motions, checkpoint, args)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    report['split'] = args.split
    report['model'] = str(checkpoint) if checkpoint else None
    print(f'\n{report["experiment"]}: error [m] by horizon, {report["n_windows"]} windows '
          f'from {len(report["files"])} files')
    print(format_table(report))
    for path in write_report(report, args.out):
        print(f'wrote {path}', file=sys.stderr)
    return 0
