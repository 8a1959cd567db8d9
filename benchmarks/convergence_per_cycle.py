#!/usr/bin/env python3
"""How far the online goal solve converges per cycle, by the work it does, not by the clock.

    .venv/bin/python benchmarks/convergence_per_cycle.py --clips 8 --out docs/results/bench/convergence

Issue 8 asks that a published prediction be converged (``cost_ratio`` <= 1.1
against L-BFGS run to convergence) within a 30 Hz cycle. ``hmp bench``
measures that under a wall-time budget, where the answer mixes the
algorithm with the machine's speed at that minute. This script separates
them: each set-up runs the online goal cycles of ``hmp bench`` (the test
split's reaching windows streamed at 30 Hz, warm-started, the goal the true
wrist at the end of the horizon, the preparation phase after each cycle)
with **no wall time** and a fixed number of solver iterations per cycle, so
its ``cost_ratio`` and goal error are the same on any machine and under any
load. Set-ups (``NAME:key=value,...`` of :class:`SolverConfig`, or of
:class:`OptimizationConfig` for ``off_limb_control``, ``off_limb_states`` and
``base_position_control``, which make another problem with its own L-BFGS
references; repeatable):

* ``carried``: the shipped solver (goal rows carried for up to
  ``carried_cycles`` cycles, one iteration, its secant steps);
* ``exact_K``: an exact linearisation (one forward and backward pass) at
  the start of every one of ``K`` iterations per cycle (``carried_cycles``
  0), K = 1 .. 4.

What a cycle costs in time is then the work it did (linearisations and
rollouts per cycle, counted) times what each takes on the machine at hand,
measured here side by side in the same run (``pass_ms``): so the work a
cycle needs for a given ``cost_ratio`` can be set against a 33 ms cycle.
The solve times printed beside them are this run's, on whatever else the
machine was doing (written in the report's notes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.goal_cycles_side_by_side import TOP_LEVEL_KEYS, cost_ratios, parse_setup  # noqa: E402
from benchmarks.timing import compare  # noqa: E402
from hmp_ros import state as state_layout  # noqa: E402
from hmp_ros.bench import cycles  # noqa: E402
from hmp_ros.bench import data as bench_data  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.optim import gauss_newton  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402
from hmp_ros.skeleton import KEY_POINT_INDEX  # noqa: E402

HORIZON = 30
DEFAULT_SETUPS = ['carried:max_iterations=1'] + \
    [f'exact_{k}:carried_cycles=0,max_iterations={k}' for k in range(1, 5)]


def pass_times(predictor, clip, config) -> dict:
    """Median ms of one linearisation (forward + backward, as a cycle makes it)
    and of one plain batched rollout (a trial or secant step), interleaved."""
    start = clip.first_cycle
    history = clip.states[start - predictor.observed + 1:start + 1]
    problem = cycles.GoalProblem(clip.name, start, state_layout.urdf_to_expmap(history, time_axis=0),
                                 clip.human, clip.goal_points()[start + HORIZON],
                                 KEY_POINT_INDEX[clip.goal_key_point], HORIZON, 0.0, 0.0, 0.0,
                                 False, np.zeros((HORIZON, 66)))
    motion, _ = cycles.build_goal_problem(predictor, problem, config)
    layout = gauss_newton._solve_layout(motion, config.solver)
    z = layout.z_from_delta(torch.full((HORIZON, 66), 1e-4, dtype=motion.dtype))
    trials = torch.full((7, HORIZON, 66), 1e-4, dtype=motion.dtype)

    prior = gauss_newton._Prior(layout, motion)

    def linearise():        # with the prior: the goal-only path the cycles take
        gauss_newton._linearise(motion, layout, z, None, prior)

    def rollout():
        with torch.no_grad():
            motion.human.batch_rollout(trials)

    medians = compare({'linearisation': linearise, 'rollout': rollout}, repeats=21)
    return {name: seconds * 1e3 for name, seconds in medians.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--model', type=Path, default=models_path('hmp_default.safetensors'))
    parser.add_argument('--clips', type=int, default=8, help='reaching clips (8)')
    parser.add_argument('--cycles', type=int, default=24, help='cycles per clip (24)')
    parser.add_argument('--reference-every', type=int, default=3, metavar='N',
                        help='an L-BFGS reference for every N-th cycle (3)')
    parser.add_argument('--reference-iterations', type=int, default=1000, metavar='N',
                        help="the L-BFGS references' iteration cap (1000, as hmp bench: capped at "
                             '100, about half stopped short of convergence)')
    parser.add_argument('--setup', action='append', default=None, metavar='NAME:key=value,...',
                        help='a solver set-up (repeatable; default: carried, exact_1 .. exact_4)')
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    if args.clips < 1 or args.cycles < 1 or args.reference_every < 1:
        parser.error('--clips, --cycles and --reference-every must be positive')
    torch.set_num_threads(args.threads)
    setups = [parse_setup(s) for s in (args.setup or DEFAULT_SETUPS)]

    predictor = MotionPredictor.from_checkpoint(args.model)
    clips = bench_data.reaching_clips(args.data, args.clips, predictor.rate)
    base = OptimizationConfig.default()
    load_start = os.getloadavg()
    started = time.time()
    rows, known = {}, {}
    for name, overrides in setups:
        # Keys of OptimizationConfig itself (off_limb_control, ...) make another
        # problem: its own L-BFGS references.
        top = {k: overrides.pop(k) for k in list(overrides) if k in TOP_LEVEL_KEYS}
        problem_config = base.replace(**top)
        config = problem_config.with_solver(wall_time=None, **overrides)
        run = cycles.goal_cycles(predictor, clips, config, args.clips * args.cycles, HORIZON,
                                 args.reference_every, progress=lambda m: print(f'  {m}', flush=True),
                                 label=name)
        reference = cycles.reference_config(problem_config, args.reference_iterations)
        ratios = cost_ratios(predictor, [run], reference,
                             known.setdefault(tuple(sorted(top.items())), {}))
        rows[name] = {
            'solver': dict(overrides), 'problem': top,
            'cycles': len(run.cycle_ms), 'problems': len(ratios),
            'cost_ratio': {'p50': float(np.median(ratios)), 'p75': float(np.percentile(ratios, 75)),
                           'p95': float(np.percentile(ratios, 95))},
            'goal_error_m_median': float(np.median(run.goal_error)),
            'linearisations_per_cycle': float(np.mean(run.linearisations)),
            'iterations_per_cycle': float(np.mean(run.iterations)),
            'preparations_per_cycle': len(run.prepare_ms) / max(1, len(run.cycle_ms)),
            'solve_ms_p50': float(np.median(run.solve_ms)),
            'compute_ms_p50': float(np.median(run.compute_ms)),
        }
        r = rows[name]
        print(f"{name:<10} cost_ratio p50 {r['cost_ratio']['p50']:.2f} (p75 {r['cost_ratio']['p75']:.2f}), "
              f"goal error {r['goal_error_m_median'] * 100:.2f} cm, "
              f"{r['linearisations_per_cycle']:.2f} linearisations + "
              f"{r['preparations_per_cycle']:.2f} preparations a cycle, solve {r['solve_ms_p50']:.1f} ms",
              flush=True)
    passes = pass_times(predictor, clips[0], base)
    report = {
        'setups': rows, 'pass_ms': passes,
        'settings': {'model': str(args.model), 'data': str(args.data), 'clips': len(clips),
                     'cycles_per_clip': args.cycles, 'reference_every': args.reference_every,
                     'threads': args.threads, 'reference': 'L-BFGS, 100 iterations, cold start'},
        'notes': [f'load average at the start {load_start[0]:.2f}, at the end {os.getloadavg()[0]:.2f}; '
                  'cost_ratio, goal error and the counts do not depend on the machine; '
                  'the times (solve_ms, compute_ms, pass_ms) are this run\'s',
                  f'wall time {time.time() - started:.0f} s'],
    }
    print(f"one linearisation {passes['linearisation']:.1f} ms, one batched rollout "
          f"{passes['rollout']:.1f} ms on this machine now")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'convergence.json').write_text(json.dumps(report, indent=2) + '\n')
        print(f'wrote {args.out / "convergence.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
