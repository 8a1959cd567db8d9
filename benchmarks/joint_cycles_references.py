#!/usr/bin/env python3
"""The joint cycles of ``hmp bench`` alone, by plan budget and solver set-up: the
closed-loop crossing on the shipped walks, with L-BFGS references for a few plans of each.

    .venv/bin/python benchmarks/joint_cycles_references.py [--clips 5] [--budget 0.08 --budget 0.12]
        [--setup numpy:robot_block=true --setup torch:robot_block=false] [--out DIR]

Each clip runs under every ``--budget`` and ``--setup`` (solver keys, as in
``goal_cycles_side_by_side.py``) in turn, the first of them rotating from clip
to clip (side by side: the same minutes of the machine for each), a few plans
of each are solved again by L-BFGS from a cold start, and each gets the cycle
times, collision frames, plan statuses and the median ``cost_ratio``, as
``hmp bench`` computes them (about a minute per run and clip with the
references). One torch thread; the times are this machine's at this minute
(run it alone). ``--out`` writes ``joint_cycles.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hmp_ros.bench import JOINT_HORIZON, PLAN_RATE_HZ, ROBOT_FRAME, ROBOT_URDF  # noqa: E402
from benchmarks.goal_cycles_side_by_side import parse_setup  # noqa: E402
from hmp_ros.bench import cycles, data  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.resources import config_path, models_path  # noqa: E402
from hmp_ros.robot.model import RobotModel  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--clips', type=int, default=5, help='shipped walks (5)')
    parser.add_argument('--budget', type=float, action='append', default=None,
                        help='s per plan, repeatable (0.08)')
    parser.add_argument('--references', type=int, default=3, help='plans per clip (3)')
    parser.add_argument('--reference-iterations', type=int, default=1000,
                        help="L-BFGS iterations of a plan's reference (1000, as hmp bench)")
    parser.add_argument('--config', type=Path, default=None, help='optimisation YAML')
    parser.add_argument('--setup', action='append', default=None, metavar='NAME:key=value,...',
                        help='solver keys over the config, repeatable (default: the config)')
    parser.add_argument('--out', type=Path, default=None, help='directory for joint_cycles.json')
    args = parser.parse_args(argv)
    budgets = args.budget or [0.08]
    torch.set_num_threads(1)
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    robot = RobotModel.from_urdf(config_path(ROBOT_URDF), [ROBOT_FRAME])
    config = OptimizationConfig.from_yaml(args.config) if args.config else OptimizationConfig.default()
    setups = dict(map(parse_setup, args.setup)) if args.setup else {'config': {}}
    runs = {(name, b): [] for name in setups for b in budgets}
    keys = list(runs)
    for n, clip in enumerate(data.shipped_clips(args.clips)):
        for name, budget in keys[n % len(keys):] + keys[:n % len(keys)]:
            runs[name, budget].append(cycles.joint_cycles(
                predictor, [clip], config.with_solver(**setups[name]), robot, ROBOT_FRAME,
                JOINT_HORIZON, PLAN_RATE_HZ, budget, args.references, progress=print))
    reference = cycles.reference_config(config, args.reference_iterations)
    results = {}
    for (name, budget), clip_runs in runs.items():
        ratios = []
        for problem in (p for run in clip_runs for p in run.problems):
            ref = cycles.solve_joint_reference(predictor, robot, problem, reference, ROBOT_FRAME)
            ratios.append(problem.gn_cost / ref['cost'])
            print(f'{name}, budget {budget:g} s, {problem.clip} frame {problem.frame}: online '
                  f'{problem.gn_cost:.4g} in {problem.gn_solve_ms:.0f} ms, L-BFGS '
                  f'{ref["cost"]:.4g} ({ref["iterations"]} iterations), ratio {ratios[-1]:.3f}')
        cycle = np.concatenate([run.cycle_ms for run in clip_runs])
        solve = np.concatenate([run.solve_ms for run in clip_runs])
        status = sum((run.status for run in clip_runs), Counter())
        summary = results[f'{name} {budget:g}'] = {
            'setup': setups[name], 'budget_s': budget, 'plans': int(cycle.size),
            'cycle_p50_ms': float(np.percentile(cycle, 50)),
            'cycle_p95_ms': float(np.percentile(cycle, 95)),
            'solve_p50_ms': float(np.percentile(solve, 50)),
            'collision_frames': int(sum(run.collisions for run in clip_runs)),
            'min_distance_m': float(min(min(run.min_distance) for run in clip_runs)),
            'status': dict(status), 'cost_ratio_median': float(np.median(ratios)),
            'cost_ratios': [float(r) for r in ratios]}
        print(f"{name}, budget {budget:g} s: joint cycles p50 / p95 {summary['cycle_p50_ms']:.1f} / "
              f"{summary['cycle_p95_ms']:.1f} ms over {summary['plans']} plans; collision frames "
              f"{summary['collision_frames']}; min distance {summary['min_distance_m']:.3f} m; "
              f"statuses {summary['status']}; cost_ratio median "
              f"{summary['cost_ratio_median']:.3f} over {len(ratios)} references")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'joint_cycles.json').write_text(json.dumps(
            {'argv': sys.argv[1:] if argv is None else list(argv), 'results': results}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
