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
    parser.add_argument('--threads', type=int, default=1,
                        help='torch intra-op threads (default 1, as predictor_node and hmp '
                             'bench: the closed loop plans within wall-time budgets, and two '
                             'threads beside another process make cycles seconds long)')
    parser.add_argument('--start', choices=('history', 'network'), default='history',
                        help="how the network's prediction starts: from the history's last "
                             "velocity and acceleration (default) or from the network's own "
                             'first step (hmp_ros.model.history_start)')


def _checkpoint(args) -> Path | None:
    """The checkpoint to score, loaded once here so that a bad one fails in
    one line before any data is converted."""
    from ..evaluation.methods import default_model_path
    from ..model.checkpoint import CheckpointError, load_checkpoint

    if args.no_model:
        return None
    path = args.model
    if path is not None and not path.exists():
        raise CommandError(f'{path}: no such checkpoint')
    path = path if path is not None else default_model_path()
    if path is None:
        return None
    try:
        load_checkpoint(path)
    except CheckpointError as exc:
        hint = '' if args.model is not None else ' (the shipped model; --no-model skips it)'
        raise CommandError(f'{exc}{hint}') from None
    return path


def _config(args):
    """The --config file, validated before any work (None: the experiment's default)."""
    from ..optim.config import OptimizationConfig

    if args.config is None:
        return None
    if not args.config.is_file():
        raise CommandError(f'{args.config}: no such config file')
    return OptimizationConfig.from_yaml(args.config)   # ConfigError: one line naming file, key


def _default_model_files(motions) -> list:
    """Names of the bag motions read with the default human model (no description)."""
    from ..bag_io import has_robot_description

    return [m.name for m in motions
            if Path(m.source).suffix != '.bvh' and not has_robot_description(m.source)]


def _print_notes(notes: dict, n_files: int) -> None:
    default = notes['default_human_model']
    if default['files']:
        print(f"note: {len(default['files'])} of {n_files} files scored with the default human "
              f"model {default['model']!r} (no /human/robot_description): "
              + ', '.join(default['files']))


def _closed_loop(args, motions, checkpoint, config, out_dir: Path, notes: dict) -> None:
    import json

    from ..evaluation.closed_loop import format_closed_loop, run_experiment
    from ..evaluation.experiments import _default_config

    if checkpoint is None:
        raise CommandError('the closed_loop experiment needs a network: pass --model CKPT')
    report = run_experiment(motions, checkpoint, config or _default_config(),
                            max_windows=args.max_windows, out_dir=out_dir)
    report.update(split=args.split, model=str(checkpoint), **notes)
    print(format_closed_loop(report))
    _print_notes(notes, len(motions))
    (out_dir / 'report.json').write_text(json.dumps(report, indent=2) + '\n')


def _score(args, motions, checkpoint, config, out_dir: Path, notes: dict) -> None:
    """Run the experiment, print its table, write report.json (with ``notes``)
    and plots into ``out_dir``."""
    from ..evaluation.report import format_table, write_report

    if args.experiment == 'closed_loop':
        return _closed_loop(args, motions, checkpoint, config, out_dir, notes)
    if args.experiment == 'forecast':
        from ..evaluation.forecast import run_forecast
        from ..evaluation.methods import forecasters
        report = run_forecast(motions, forecasters(checkpoint, args.start), stride=args.stride)
    else:
        from ..evaluation import experiments
        # The experiment reads args.config and writes its plots into args.out.
        staged = argparse.Namespace(**{**vars(args), 'out': out_dir})
        report = experiments.run(args.experiment, motions, checkpoint, staged)
    report['split'] = args.split
    report['model'] = str(checkpoint) if checkpoint else None
    report['start'] = args.start
    report.update(notes)
    print(f'\n{report["experiment"]}: error [m] by horizon, {report["n_windows"]} windows '
          f'from {len(report["files"])} files')
    print(format_table(report))
    _print_notes(notes, len(motions))
    write_report(report, out_dir)


def run(args: argparse.Namespace) -> int:
    from ..bag_io import DEFAULT_HUMAN_MODEL
    from ..dataset import DataError, load_motions
    from ..safe_io import staged_directory

    if args.stride < 1:
        raise CommandError('--stride must be at least 1')
    if args.threads < 1:
        raise CommandError('--threads must be at least 1')
    if args.max_windows is not None and args.max_windows < 1:
        raise CommandError('--max-windows must be at least 1')
    if args.out.exists() and not args.out.is_dir():
        raise CommandError(f'{args.out}: exists and is not a directory')
    # Every input is checked before the (long) conversion and scoring start.
    for path in args.data:
        if not path.exists():
            raise CommandError(f'{path}: no such file or directory')
    checkpoint = _checkpoint(args)
    config = _config(args)
    import torch
    torch.set_num_threads(args.threads)
    try:
        motions = load_motions(args.data, cache_dir=args.cache_dir, split=args.split)
    except DataError as exc:
        raise CommandError(str(exc)) from exc
    if not motions:
        raise CommandError(f'no {args.split} files in {" ".join(map(str, args.data))}'
                           + (' (try --split all)' if args.split != 'all' else ''))
    defaulted = _default_model_files(motions)
    print(f'{args.experiment}: {len(motions)} files ({args.split} split)'
          + (f', model {checkpoint}' if checkpoint else ', no model'), file=sys.stderr)
    # Scores of a subject read with another body's segment lengths shift
    # (issue 9: constant velocity 6.72 vs 6.48 at 1 s): the report says so
    # (bag_io has warned once per such bag on stderr).
    notes = {'default_human_model': {'model': DEFAULT_HUMAN_MODEL, 'files': defaulted}}
    # Everything is written into a hidden staging directory and moved into
    # --out at the end: a failed run leaves no partial report.
    with staged_directory(args.out) as out_dir:
        try:
            _score(args, motions, checkpoint, config, out_dir, notes)
        except ValueError as exc:
            raise CommandError(str(exc)) from exc
        written = sorted(p.relative_to(out_dir) for p in out_dir.rglob('*') if p.is_file())
    for rel in written:
        print(f'wrote {args.out / rel}', file=sys.stderr)
    return 0
