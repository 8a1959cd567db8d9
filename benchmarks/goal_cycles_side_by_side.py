#!/usr/bin/env python3
"""Online goal cycles of four solver set-ups, side by side on the same clips.

    .venv/bin/python benchmarks/goal_cycles_side_by_side.py --clips 12 --out docs/results/bench/side_by_side

The set-ups, each clip streamed through each in turn (so that the machine's
drift over minutes falls on all three alike), as ``hmp bench`` streams its
goal cycles (the test split's reaching windows, the goal the true wrist at
the end of the horizon, ``--budget`` seconds per solve):

* ``no_preparation``: the carried goal rows refreshed inside the cycle that
  finds them due (no preparation phase);
* ``prepared``: the shipped set-up, a preparation phase after each cycle
  (:meth:`OnlinePredictor.prepare`), timed apart from the cycle;
* ``speculative``: ``prepared`` plus ``solver.speculative_step``;
* ``every_cycle``: an exact linearisation in every cycle (``carried_cycles``
  0), what the carried rows stand in for.

Prints and writes (``--out``) per set-up: cycle p50 / p95, the share of
cycles that linearised inside the cycle, the published goal error, the
compute of a frame with its preparation, and with ``--reference-every N``
the median ``cost_ratio`` of every N-th cycle (the cycle's final cost over
L-BFGS run to convergence on the same problem from a cold start, as in
``hmp bench``; one reference per problem, shared by the set-ups).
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

from hmp_ros.bench import cycles  # noqa: E402
from hmp_ros.bench import data as bench_data  # noqa: E402
from hmp_ros.model.history_start import start_named  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402

# OptimizationConfig's own scalar keys that a --setup may override.
TOP_LEVEL_KEYS = ('off_limb_control', 'base_position_control', 'off_limb_states')


def cost_ratios(predictor, runs, reference, known: dict) -> list:
    """Each kept problem's online final cost over its L-BFGS reference's."""
    ratios = []
    for run in runs:
        for problem in run.problems:
            key = (problem.clip, problem.frame)
            if key not in known:
                known[key] = cycles.solve_goal_reference(predictor, problem, reference)['cost']
            if known[key] > 0:
                ratios.append(problem.gn_cost / known[key])
    return ratios


def parse_setup(text: str):
    """``NAME:key=value,...`` -> (name, overrides of :class:`SolverConfig`, or of
    :class:`OptimizationConfig` for its own keys such as ``off_limb_control``);
    values are true / false, ints, floats, None or strings."""
    name, _, body = text.partition(':')
    if not name:
        raise SystemExit(f'set-up {text!r}: expected NAME:key=value,...')
    overrides = {}
    for part in filter(None, body.split(',')):
        key, sep, value = part.partition('=')
        if not sep:
            raise SystemExit(f'set-up {text!r}: {part!r} is not key=value')
        if value.lower() in ('true', 'false'):
            overrides[key] = value.lower() == 'true'
            continue
        for kind in (int, float):
            try:
                overrides[key] = kind(value)
                break
            except ValueError:
                continue
        else:
            overrides[key] = None if value == 'None' else value
    return name, overrides


def summary(runs, settle: int = 5) -> dict:
    cat = lambda name: np.concatenate([getattr(r, name) for r in runs]).astype(float)  # noqa: E731
    cycle, compute = cat('cycle_ms'), cat('compute_ms')
    lin, error = cat('linearisations'), cat('goal_error')
    # A clip's first cycles catch up from a cold start; past them the goal only
    # moves with the clip, which is what a running node mostly sees.
    settled = np.concatenate([np.asarray(r.goal_error[settle:], float) for r in runs]
                             or [np.zeros(0)])
    prepare = [v for r in runs for v in r.prepare_ms]
    return {'cycles': int(cycle.size),
            'goal_error_settled_p90_mm': float(np.percentile(settled, 90) * 1e3)
            if settled.size else None,
            'settle_cycles': settle,
            'cycle_p50_ms': float(np.percentile(cycle, 50)),
            'cycle_p95_ms': float(np.percentile(cycle, 95)),
            'linearising_share': float(np.mean(lin > 0)),
            'goal_error_median_mm': float(np.median(error) * 1e3),
            'goal_error_p90_mm': float(np.percentile(error, 90) * 1e3),
            'preparations': len(prepare),
            'compute_per_frame_mean_ms': float(compute.mean()),
            'compute_per_frame_p95_ms': float(np.percentile(compute, 95))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--clips', type=int, default=12, help='reaching clips (12)')
    parser.add_argument('--cycles', type=int, default=30, help='cycles per clip (30)')
    parser.add_argument('--budget', type=float, default=0.025, help='s per solve (0.025)')
    parser.add_argument('--reference-every', type=int, default=0, metavar='N',
                        help='cost_ratio of every N-th cycle against L-BFGS (0: off)')
    parser.add_argument('--reference-iterations', type=int, default=1000, metavar='N',
                        help="the L-BFGS references' iteration cap (1000, as hmp bench: capped at "
                             '100, about half stopped short of convergence)')
    parser.add_argument('--setup', action='append', default=None, metavar='NAME:key=value,...',
                        help='instead of the four set-ups: solver overrides (repeatable); '
                             'the key prepare=0 turns the preparation phase off, native=false '
                             'the C rollout kernel')
    parser.add_argument('--stride', type=int, default=1, metavar='N',
                        help='a cycle on every N-th frame, as a node at 30 / N Hz (1)')
    parser.add_argument('--settle', type=int, default=5, metavar='N',
                        help="the goal error's tail is also given without each clip's first N "
                             'cycles, the catch-up from a cold start (5)')
    parser.add_argument('--model', type=Path, default=None,
                        help='checkpoint (default: the shipped model)')
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    if args.stride < 1:
        parser.error('--stride must be at least 1')
    torch.set_num_threads(1)
    predictor = MotionPredictor.from_checkpoint(args.model or models_path('hmp_default.safetensors'))
    clips = bench_data.reaching_clips(args.data, args.clips, predictor.rate)
    if not clips:
        parser.error(f'{args.data}: no reaching windows in the test split')
    base = OptimizationConfig.default().with_solver(wall_time=args.budget)
    configs = {'no_preparation': (base, False), 'prepared': (base, True),
               'speculative': (base.with_solver(speculative_step=True), True),
               'every_cycle': (base.with_solver(carried_cycles=0), False)}
    predictors, problems = {}, {}
    if args.setup:
        configs = {}
        for name, overrides in map(parse_setup, args.setup):
            prepare = bool(overrides.pop('prepare', 1))
            # start=history|network: how that set-up's predictions start
            # (hmp_ros.model.history_start); the same weights.
            if 'start' in overrides:
                predictors[name] = MotionPredictor.from_checkpoint(
                    args.model or models_path('hmp_default.safetensors'),
                    start=start_named(str(overrides.pop('start'))))
            # native=false: the same weights with the torch rollout loop only
            # (hmp_ros.model.native off), to set the C kernel beside it; native=true
            # is the default predictor, and shares its references.
            if not overrides.pop('native', True):
                if name not in predictors:
                    predictors[name] = MotionPredictor.from_checkpoint(
                        args.model or models_path('hmp_default.safetensors'))
                predictors[name].decoder.native = None
            # Keys of OptimizationConfig itself (off_limb_control, ...) change the
            # problem, so that set-up gets its own references below.
            top = {k: overrides.pop(k) for k in list(overrides) if k in TOP_LEVEL_KEYS}
            if top:
                problems[name] = base.replace(**top)
            configs[name] = (problems.get(name, base).with_solver(**overrides), prepare)
    cycles.goal_cycles(predictor, clips[:1], base, 5, 30)            # untimed warm-up
    runs = {name: [] for name in configs}
    for n, clip in enumerate(clips):
        for name in configs:
            config, prepare = configs[name]
            runs[name].append(cycles.goal_cycles(predictors.get(name, predictor), [clip], config,
                                                 args.cycles, 30,
                                                 args.reference_every, prepare=prepare,
                                                 stride=args.stride))
        print(f'[side by side] clip {n + 1}/{len(clips)}', file=sys.stderr, flush=True)
    result = {name: summary(r, args.settle) for name, r in runs.items()}
    if args.reference_every:
        # After every timed cycle, so that the references do not disturb them.
        known = {}
        for name, r in runs.items():
            # Each set-up's own problems: another start or other weights are
            # another problem.
            reference = cycles.reference_config(problems.get(name, OptimizationConfig.default()),
                                                 args.reference_iterations)
            ratios = cost_ratios(predictors.get(name, predictor), r, reference,
                                 known if name not in predictors and name not in problems else {})
            result[name]['cost_ratio_median'] = float(np.median(ratios)) if ratios else None
            result[name]['cost_ratio_p75'] = float(np.percentile(ratios, 75)) if ratios else None
            result[name]['cost_ratio_p90'] = float(np.percentile(ratios, 90)) if ratios else None
            result[name]['cost_ratios'] = len(ratios)
            print(f'[side by side] {name}: {len(ratios)} references', file=sys.stderr, flush=True)
    lines = ['| set-up | cycles | cycle p50 / p95 [ms] | linearising in the cycle | '
             'goal error median / p90 [mm] | preparations | compute per frame mean / p95 [ms] '
             '| cost_ratio median / p75 / p90 | goal error p90 after each clip\'s first '
             f'{args.settle} cycles [mm] |',
             '|---|---|---|---|---|---|---|---|---|']
    for name, f in result.items():
        ratio = f.get('cost_ratio_median')
        tail = '' if ratio is None else f" / {f['cost_ratio_p75']:.2f} / {f['cost_ratio_p90']:.2f}"
        settled = f.get('goal_error_settled_p90_mm')
        lines.append(f"| {name} | {f['cycles']} | {f['cycle_p50_ms']:.1f} / {f['cycle_p95_ms']:.1f} "
                     f"| {f['linearising_share']:.1%} | {f['goal_error_median_mm']:.1f} / "
                     f"{f['goal_error_p90_mm']:.1f} | {f['preparations']} | "
                     f"{f['compute_per_frame_mean_ms']:.1f} / {f['compute_per_frame_p95_ms']:.1f} "
                     f"| {'-' if ratio is None else f'{ratio:.2f}'}{tail} "
                     f"| {'-' if settled is None else f'{settled:.1f}'} |")
    text = '\n'.join(lines)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'side_by_side.json').write_text(json.dumps(
            {'clips': len(clips), 'budget_s': args.budget, 'reference_every': args.reference_every,
             'stride': args.stride,
             'setups': result}, indent=1))
        (args.out / 'README.md').write_text(
            '# Goal cycles side by side\n\n`benchmarks/goal_cycles_side_by_side.py --clips '
            f'{args.clips} --cycles {args.cycles} --budget {args.budget:g} --reference-every '
            f'{args.reference_every} --stride {args.stride} --settle {args.settle}' + ''.join(f' --setup {t}' for t in args.setup or []) +
            '`: each clip through each set-up in turn, one torch thread, '
            'nothing else of the project running.\n\n' + text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
