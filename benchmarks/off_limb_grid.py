#!/usr/bin/env python3
"""How ``off_limb_control``, ``off_limb_states`` and ``standing_lower_body`` are
picked: goal-informed reaching on the LOSO folds.

    .venv/bin/python benchmarks/off_limb_grid.py --folds runs/loso/pw30_8000 \\
        --weights 1,10,100,1000,10000 --states network --out docs/results/loso/limb/network_states

Each leave-one-style-out fold's last checkpoint (trained without its style)
runs the reaching experiment (:func:`hmp_ros.evaluation.experiments.reaching`,
the prediction started from the history) on up to ``--windows`` raise-onset
windows of its style's training-split clips, once per weight and states:
c_c's weight on delta's channels off the goal wrist's limb, and where the
states off the limb come from ('network': the network's own prediction,
'optimised': the rollout with delta, the paper's), all else the shipped
``config/optimization.yaml``. Reported per set-up and fold: the goal-informed
body error at 1 s over the network's, and the wrist's distance to its goal at
1 s. The rule the shipped set-up was picked by: the lowest mean ratio over the
folds. The test split is never read.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros import dataset  # noqa: E402
from hmp_ros.evaluation.experiments import reaching  # noqa: E402
from hmp_ros.model.history_start import start_named  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.model.training import last_checkpoint_path  # noqa: E402
from hmp_ros.optim.config import OFF_LIMB_STATES, STANDING_LOWER_BODY, OptimizationConfig  # noqa: E402


def _shown(path: Path) -> str:
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _key(weight: float, states: str, lower_body: str = 'network') -> str:
    """A set-up's key in the results: the weight alone for the paper's states (as
    the first grid wrote them), else weight/states, and /held for a held lower body."""
    key = f'{weight:g}' if states == 'optimised' else f'{weight:g}/{states}'
    return key if lower_body == 'network' else f'{key}/{lower_body}'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--folds', type=Path, default=ROOT / 'runs/loso/pw30_8000',
                        help='directory of <style>.safetensors fold runs')
    parser.add_argument('--weights', default='1,100,1000,10000')
    parser.add_argument('--states', default='optimised',
                        help="off_limb_states values, comma-separated (optimised)")
    parser.add_argument('--lower-body', default='network',
                        help="standing_lower_body values, comma-separated (network)")
    parser.add_argument('--windows', type=int, default=64, help='raise-onset windows a fold (64)')
    parser.add_argument('--style', action='append', default=[], help='only these folds')
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    weights = [float(w) for w in args.weights.split(',')]
    if any(w <= 0 for w in weights):
        parser.error('--weights must be positive')
    states = args.states.split(',')
    if any(s not in OFF_LIMB_STATES for s in states):
        parser.error(f'--states must be among {OFF_LIMB_STATES}')
    lower = args.lower_body.split(',')
    if any(b not in STANDING_LOWER_BODY for b in lower):
        parser.error(f'--lower-body must be among {STANDING_LOWER_BODY}')
    setups = [(w, s, b) for b in lower for s in states for w in weights]
    torch.set_num_threads(1)
    styles = args.style or sorted({dataset.style_of(m.name)
                                   for m in dataset.load_motions([args.data], split='train',
                                                                 progress=False)})
    shipped = OptimizationConfig.default()
    results = {}
    for style in styles:
        checkpoint = last_checkpoint_path(args.folds / f'{style}.safetensors')
        if not checkpoint.exists():
            parser.error(f'{checkpoint}: no fold checkpoint (scripts/leave_one_style_out.py)')
        motions = [m for m in dataset.scoring_motions([args.data], style, progress=False)
                   if dataset.content_of(m.name).startswith('raise-up')]
        predictor = MotionPredictor.from_checkpoint(checkpoint, dtype=torch.float64,
                                                    start=start_named('history'))
        predictor.use_delta_mode(shipped.delta_mode)
        results[style] = {}
        for weight, where, body in setups:
            started = time.perf_counter()
            report, _ = reaching(predictor, motions,
                                 shipped.replace(off_limb_control=weight, off_limb_states=where,
                                                 standing_lower_body=body),
                                 max_windows=args.windows)
            m = report['methods']
            ratio = m['optimized_goal']['body'][-1] / m['network']['body'][-1]
            results[style][_key(weight, where, body)] = {
                'goal_over_network_1s': ratio, 'windows': report['n_windows'],
                'wrist_to_goal_1s_m': m['optimized_goal']['wrist'][-1],
                'network_wrist_1s_m': m['network']['wrist'][-1],
                'body': {k: m[k]['body'] for k in ('zero_velocity', 'network', 'optimized_goal')},
                'wall_s': time.perf_counter() - started}
            print(f'[off-limb grid] {style} x {_key(weight, where, body)}: goal / network at 1 s {ratio:.3f}, '
                  f"wrist {m['optimized_goal']['wrist'][-1] * 100:.1f} cm from the goal",
                  file=sys.stderr, flush=True)
    lines = ['| off_limb_control | off_limb_states | standing_lower_body | ' + ' | '.join(styles)
             + ' | mean | folds at most 0.7 |', '|---' * (len(styles) + 5) + '|']
    for weight, where, body in setups:
        key = _key(weight, where, body)
        ratios = [results[s][key]['goal_over_network_1s'] for s in styles]
        lines.append(f'| {weight:g} | {where} | {body} | ' + ' | '.join(f'{r:.3f}' for r in ratios)
                     + f' | **{sum(ratios) / len(ratios):.3f}** | {sum(r <= 0.7 for r in ratios)} |')
    table = '\n'.join(lines)
    print(table)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'off_limb_grid.json').write_text(json.dumps(
            {'folds': _shown(args.folds), 'windows': args.windows, 'weights': weights,
             'states': states, 'lower_body': lower, 'results': results}, indent=1))
        (args.out / 'README.md').write_text(
            '# `off_limb_control`, `off_limb_states` and `standing_lower_body` on the '
            'leave-one-style-out folds\n\n'
            f'`benchmarks/off_limb_grid.py --folds {_shown(args.folds)} --weights {args.weights} '
            f'--states {args.states} --lower-body {args.lower_body} --windows {args.windows}`: goal-informed / network body error at 1 s on each '
            "held-out style's raise-onset windows (the wrist goal at 1 s), the prediction "
            'started from the history, all else the shipped optimisation settings.\n\n'
            + table + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
