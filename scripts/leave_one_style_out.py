#!/usr/bin/env python3
"""Leave-one-style-out validation: for each capture style, train without it, score on it.

    scripts/leave_one_style_out.py                       # both configurations, all styles
    scripts/leave_one_style_out.py --config full=all --steps 400 --style elderly
    scripts/leave_one_style_out.py --config fullskip=all+skip     # + --velocity-skip
    scripts/leave_one_style_out.py --config small=mirror,scale,warp,noise0.2+skip  # noise x 0.2
    scripts/leave_one_style_out.py --config half=mirror,scale,warp,noise@0.5+skip  # on half the windows
    scripts/leave_one_style_out.py --config h128=all+skip+3x128   # a 3 x 128 network (default 3 x 256)
    scripts/leave_one_style_out.py --config level=mirror,scale,warp,noise2u@0.75+skip+level
                    # noise of every level up to 2 x on 3/4 of the windows; --noise-level-input

Each fold trains ``hmp train --hold-out-style STYLE`` for the same number of
steps (so configurations compare at equal length), then forecasts the held-out
style's training-split clips (the test split stays untouched) with the fold's
*last* checkpoint (no selection on the held-out clips) beside both baselines.
Every fold's result is written as it comes to ``<results>/<config>/<style>.json``
and the summary table to ``<results>/README.md``; a fold already there is
skipped, and an interrupted fold resumes from its ``.last`` checkpoint, so the
whole study can run across sessions.

``--reaching N`` also runs the reaching experiment (Table I) with the fold's
last checkpoint on up to N of the held-out style's raise-up windows
(``<results>/<config>/<style>.reaching.json``): the goal-informed body error
at 1 s against the network's, on people of a style the network never saw.
Folds trained already get it on the next run.

``--start`` picks how the fold's network starts its prediction
(:mod:`hmp_ros.model.history_start`): from the history's last velocity and
acceleration (``history``, the default since 2026-12-17, results in
``<results>/<config>_history/``) or from the network's own first step
(``network``, results in ``<results>/<config>/``, as all results before).
Re-scoring a trained fold with the other start does not train again.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import List, Optional, Tuple

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros import dataset  # noqa: E402
from hmp_ros.evaluation.forecast import run_forecast  # noqa: E402
from hmp_ros.evaluation.methods import forecasters  # noqa: E402
from hmp_ros.model.history_start import STARTS  # noqa: E402
from hmp_ros.model.network import parse_size  # noqa: E402
from hmp_ros.model.training import last_checkpoint_path  # noqa: E402

HORIZONS_MS = (33.3, 125, 250, 375, 500, 625, 750, 875, 1000)
DEFAULT_CONFIGS = ('rotation=none', 'full=all')
SAVE_EVERY = 1000


DEFAULT_NETWORK = (3, 256)     # layers, hidden: the shipped model's
NETWORK_FLAGS = {'skip': '--velocity-skip', 'level': '--noise-level-input',
                 'anchor': '--noise-anchored'}


def parse_augment(spec: str) -> Tuple[str, Tuple[str, ...], Tuple[int, int]]:
    """'all+skip+level+3x128' -> ('all', ('--velocity-skip', '--noise-level-input'),
    (3, 128)): the --augment list, then in any order '+skip' (--velocity-skip),
    '+level' (--noise-level-input), '+anchor' (--noise-anchored), '+pwW'
    (--position-weight W) and '+LxH'
    (layers x hidden)."""
    augment, *options = spec.split('+')
    flags, network = [], DEFAULT_NETWORK
    for option in options:
        if option in NETWORK_FLAGS:
            flags.append(NETWORK_FLAGS[option])
            continue
        weight = re.fullmatch(r'pw([0-9]+(?:\.[0-9]*)?)', option)
        if weight:
            flags += ['--position-weight', weight.group(1)]
            continue
        try:
            network = parse_size(option)
        except ValueError:
            raise ValueError(f"{spec!r}: unknown option {option!r} "
                             f"({', '.join(NETWORK_FLAGS)}, pwWEIGHT or LAYERSxHIDDEN)") from None
    return augment, tuple(flags), network


def training_arguments(spec: str) -> List[str]:
    """The ``hmp train`` arguments of a configuration's AUGMENT[+options] spec.

    In the --augment list, 'noise0.2' is the input noise at 0.2 x its default
    sigmas; 'noise@0.5' (or 'noise0.2@0.5') puts it on half the windows, the
    others clean; 'noise2u' gives each window its own scale, uniform in [0, 2]
    (--noise-uniform); 'noiseb0' puts none on the base position (b: its scale,
    --noise-base-scale).
    """
    augment, flags, (layers, hidden) = parse_augment(spec)
    items, extra = [], []
    for item in augment.split(','):
        match = re.fullmatch(r'noise([0-9.]*)(u?)(?:b([0-9.]+))?(?:@([0-9.]+))?', item.strip())
        if not match:
            items.append(item)
            continue
        items.append('noise')
        if match.group(1):
            extra += ['--noise-scale', match.group(1)]
        if match.group(2):
            extra.append('--noise-uniform')
        if match.group(3):
            extra += ['--noise-base-scale', match.group(3)]
        if match.group(4):
            extra += ['--noise-fraction', match.group(4)]
    return ['--augment', ','.join(items), '--hidden', str(hidden), '--layers', str(layers),
            *flags, *extra]


def train_fold(args, name: str, augment: str, style: str, out: Path) -> None:
    last = last_checkpoint_path(out)
    command = [sys.executable, '-m', 'hmp_ros.cli', 'train', '--data', str(args.data),
               '--out', str(out), '--hold-out-style', style, *training_arguments(augment),
               '--max-steps', str(args.steps),
               '--batch', '64', '--lr', '1e-3', '--epochs', '1000', '--still-start',
               # A checkpoint (and validation) every SAVE_EVERY steps: a long fold
               # cut off by the end of a session resumes from its last one.
               '--val-every', str(min(args.steps, SAVE_EVERY)), '--seed', '0', '--device', 'cpu',
               '--threads', str(args.threads), '--no-progress']
    if last.exists():
        command += ['--resume', str(last)]
    print(f'[{name}/{style}] training {args.steps} steps'
          + (' (resuming)' if last.exists() else ''), flush=True)
    subprocess.run(command, check=True, cwd=ROOT)


def score_fold(args, style: str, checkpoint: Path) -> dict:
    motions = dataset.scoring_motions([args.data], style)
    result = run_forecast(motions, forecasters(checkpoint, args.start), horizons_ms=HORIZONS_MS)
    result['start'] = args.start
    result['style'] = style
    result['checkpoint'] = str(checkpoint.relative_to(ROOT) if checkpoint.is_relative_to(ROOT)
                               else checkpoint)
    return result


def reach_fold(args, style: str, checkpoint: Path, plots: Path) -> dict:
    """The reaching experiment on the held-out style's training-split raise-up clips."""
    from hmp_ros.evaluation import experiments

    motions = [m for m in dataset.scoring_motions([args.data], style, progress=False)
               if dataset.content_of(m.name).startswith('raise-up')]
    staged = argparse.Namespace(out=plots, max_windows=args.reaching,
                                config=None, start=args.start)
    result = experiments.run('reaching', motions, checkpoint, staged)
    from hmp_ros.optim.config import OptimizationConfig
    shipped = OptimizationConfig.default()       # what experiments.run solves with
    result['optimization'] = {'delta_mode': shipped.delta_mode,
                              'base_position_control': shipped.base_position_control,
                              'off_limb_control': shipped.off_limb_control,
                              'off_limb_states': shipped.off_limb_states,
                              'standing_lower_body': shipped.standing_lower_body}
    result['style'] = style
    result['start'] = args.start
    result['checkpoint'] = str(checkpoint.relative_to(ROOT) if checkpoint.is_relative_to(ROOT)
                               else checkpoint)
    return result


def results_name(name: str, start: str) -> str:
    """The results directory of a configuration scored with ``start``."""
    return name if start == 'network' else f'{name}_{start}'


def trained_already(args, name: str, style: str) -> bool:
    """Whether the fold was trained for ``args.steps`` (scored with either start)."""
    for start in STARTS:
        target = args.results / results_name(name, start) / f'{style}.json'
        if target.exists() and json.loads(target.read_text())['fold']['steps'] == args.steps:
            return True
    return False


def _write_json(target: Path, result: dict) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix('.tmp')
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(target)


def _reaching_cell(path: Path) -> Tuple[str, Optional[float]]:
    """('goal-informed / network | network / zero velocity' at 1 s (windows), the
    goal-informed / network ratio), or two empty cells and None without a run."""
    if not path.exists():
        return ' | ', None
    result = json.loads(path.read_text())
    m = result['methods']
    optimization = result.get('optimization', {})
    factor = optimization.get('base_position_control')
    limb = optimization.get('off_limb_control', 1.0)    # before 2026-12-17 21:00: the paper's
    states = optimization.get('off_limb_states', 'optimised')   # before 2026-12-18: the paper's
    lower = optimization.get('standing_lower_body', 'network')  # before 2026-12-18 03:00: the network's
    net = m['network']['body'][-1]
    ratio = m['optimized_goal']['body'][-1] / net
    return (f"{ratio:.2f} | {net / m['zero_velocity']['body'][-1]:.2f} "
            f"({result['n_windows']}" + ('' if factor is None else f', base {factor:g}')
            + f', off-limb {limb:g}' + ('' if states == 'optimised' else f' {states}')
            + ('' if lower == 'network' else f', lower body {lower}') + ')'), ratio


def summary(results_dir: Path) -> str:
    lines = ['# Leave-one-style-out validation', '',
             'Written by `scripts/leave_one_style_out.py`. Each row: a network trained '
             'without that style for the same number of steps, scored (last checkpoint) on the '
             "style's training-split clips. Body error (sum over the 9 key points, metres). "
             "Reaching: the goal-informed body error at 1 s over the network's, and the "
             "network's over zero velocity's, on the style's raise-onset windows "
             '(`--reaching`; their number, `base_position_control`, `off_limb_control` and, unless the paper\'s, '
             '`off_limb_states`, and `standing_lower_body` unless the network\'s, in brackets).', '']
    for config_dir in sorted(p for p in results_dir.iterdir() if p.is_dir()):
        found = sorted(p for p in config_dir.glob('*.json') if not p.name.endswith('.reaching.json'))
        # Only fold results: other studies keep their JSON beside them (limb/).
        kept = [(p, data) for p, data in ((p, json.loads(p.read_text())) for p in found)
                if 'methods' in data and 'style' in data]
        paths, folds = [p for p, _ in kept], [data for _, data in kept]
        if not folds:
            continue
        meta = folds[0].get('fold', {})
        layers, hidden = meta.get('network', DEFAULT_NETWORK)
        start = folds[0].get('start', 'network')
        lines += [f'## `{config_dir.name}` (augmentation: {meta.get("augment")}, '
                  f'{meta.get("steps")} steps, network {layers} x {hidden}, '
                  f'start: {start})', '',
                  '| held-out style | windows | net / zero vel. at 1 s | net / const. vel. at 1 s '
                  '| below const. vel. at every horizon | first frame: net / const. vel. '
                  '| reaching: goal / net at 1 s | reaching: net / zero vel. at 1 s |',
                  '|---|---|---|---|---|---|---|---|']
        ratios, reaching = [], []
        for path, fold in zip(paths, folds):
            m = fold['methods']
            net, zv, cv = (m[k]['body'] for k in ('network', 'zero_velocity', 'constant_velocity'))
            ratios.append(net[-1] / zv[-1])
            below = all(n < c for n, c in zip(net, cv))
            cell, reached = _reaching_cell(path.with_suffix('.reaching.json'))
            if reached is not None:
                reaching.append(reached)
            lines.append(f'| {fold["style"]} | {fold["n_windows"]} | {net[-1] / zv[-1]:.3f} | '
                         f'{net[-1] / cv[-1]:.3f} | {"yes" if below else "no"} | '
                         f'{net[0] / cv[0]:.2f} | {cell} |')
        lines += ['', f'Mean network / zero velocity at 1 s over {len(ratios)} folds: '
                  f'**{sum(ratios) / len(ratios):.3f}**', '']
        if reaching:
            lines += [f'Mean reaching goal-informed / network at 1 s over {len(reaching)} folds: '
                      f'**{sum(reaching) / len(reaching):.3f}** (target: at most 0.7)', '']
    return '\n'.join(lines) + '\n'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--config', action='append', default=[], metavar='NAME=AUGMENT',
                        help=f'configuration(s) to compare (default {", ".join(DEFAULT_CONFIGS)}); '
                             'AUGMENT is an --augment list, +skip adds --velocity-skip, '
                             '+level --noise-level-input, +pwW --position-weight W, '
                             '+LxH the network size')
    parser.add_argument('--style', action='append', default=[], help='only these styles')
    parser.add_argument('--steps', type=int, default=400, help='training steps per fold (400)')
    parser.add_argument('--threads', type=int, default=1, help='torch threads per fold (1)')
    parser.add_argument('--reaching', type=int, default=0, metavar='N',
                        help="also score reaching on up to N of the held-out style's raise-up "
                             'windows (0: no reaching)')
    parser.add_argument('--start', choices=sorted(STARTS), default='history',
                        help="how the fold's network starts its prediction (default: history)")
    parser.add_argument('--runs', type=Path, default=ROOT / 'runs/loso')
    parser.add_argument('--results', type=Path, default=ROOT / 'docs/results/loso')
    args = parser.parse_args()
    if not args.data.exists():
        parser.error(f'{args.data}: no such data directory')
    configs = [c.split('=', 1) for c in (args.config or DEFAULT_CONFIGS)]
    if any(len(c) != 2 for c in configs):
        parser.error('--config takes NAME=AUGMENT, e.g. full=all')
    for _, augment in configs:
        try:
            parse_augment(augment)
        except ValueError as error:
            parser.error(str(error))
    styles = args.style or sorted({dataset.style_of(m.name)
                                   for m in dataset.load_motions([args.data], split='train')})
    for style in styles:          # style-major: each style's configurations side by side
        for name, augment in configs:
            target = args.results / results_name(name, args.start) / f'{style}.json'
            out = args.runs / name / f'{style}.safetensors'
            if target.exists() and json.loads(target.read_text())['fold']['steps'] == args.steps:
                print(f'[{name}/{style}] done already: {target}', flush=True)
            else:
                out.parent.mkdir(parents=True, exist_ok=True)
                started = time.monotonic()
                if not (trained_already(args, name, style) and last_checkpoint_path(out).exists()):
                    train_fold(args, name, augment, style, out)
                result = score_fold(args, style, last_checkpoint_path(out))
                result['fold'] = {'config': name, 'augment': augment, 'steps': args.steps,
                                  'network': list(parse_augment(augment)[2]),
                                  'threads': args.threads, 'start': args.start,
                                  'wall_s': round(time.monotonic() - started, 1)}
                _write_json(target, result)
                net = result['methods']['network']['body'][-1]
                zv = result['methods']['zero_velocity']['body'][-1]
                print(f'[{name}/{style}] network / zero velocity at 1 s: {net / zv:.3f}',
                      flush=True)
            reaching_target = target.with_suffix('.reaching.json')
            if args.reaching and not reaching_target.exists():
                print(f'[{name}/{style}] reaching on up to {args.reaching} windows', flush=True)
                result = reach_fold(args, style, last_checkpoint_path(out),
                                    args.runs / name / f'{style}_reaching')
                _write_json(reaching_target, result)
            (args.results / 'README.md').write_text(summary(args.results))
    print((args.results / 'README.md').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
