#!/usr/bin/env python3
"""The joint cycles of ``hmp bench`` alone, by plan budget: the closed-loop crossing
on the shipped walks, with L-BFGS references for a few plans of each.

    .venv/bin/python benchmarks/joint_cycles_references.py [--clips 5] [--budget 0.08 --budget 0.12]

Each clip runs under every ``--budget`` in turn (side by side: the same minutes
of the machine for each), a few plans of each are solved again by L-BFGS from a
cold start, and each budget gets the cycle times, collision frames, plan
statuses and the median ``cost_ratio``, as ``hmp bench`` computes them (about
a minute per budget and clip with the references). One torch thread; the
times are this machine's at this minute (run it alone).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hmp_ros.bench import JOINT_HORIZON, PLAN_RATE_HZ, ROBOT_FRAME, ROBOT_URDF  # noqa: E402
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
    parser.add_argument('--config', type=Path, default=None, help='optimisation YAML')
    args = parser.parse_args(argv)
    budgets = args.budget or [0.08]
    torch.set_num_threads(1)
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    robot = RobotModel.from_urdf(config_path(ROBOT_URDF), [ROBOT_FRAME])
    config = OptimizationConfig.from_yaml(args.config) if args.config else OptimizationConfig.default()
    runs = {b: [] for b in budgets}
    for clip in data.shipped_clips(args.clips):
        for budget in budgets:
            runs[budget].append(cycles.joint_cycles(
                predictor, [clip], config, robot, ROBOT_FRAME, JOINT_HORIZON, PLAN_RATE_HZ,
                budget, args.references, progress=print))
    reference = cycles.reference_config(config)
    for budget, clip_runs in runs.items():
        ratios = []
        for problem in (p for run in clip_runs for p in run.problems):
            ref = cycles.solve_joint_reference(predictor, robot, problem, reference, ROBOT_FRAME)
            ratios.append(problem.gn_cost / ref['cost'])
            print(f'budget {budget:g} s, {problem.clip} frame {problem.frame}: online '
                  f'{problem.gn_cost:.4g} in {problem.gn_solve_ms:.0f} ms, L-BFGS '
                  f'{ref["cost"]:.4g} ({ref["iterations"]} iterations), ratio {ratios[-1]:.3f}')
        cycle = np.concatenate([run.cycle_ms for run in clip_runs])
        status = sum((run.status for run in clip_runs), Counter())
        print(f'budget {budget:g} s: joint cycles p50 / p95 {np.percentile(cycle, 50):.1f} / '
              f'{np.percentile(cycle, 95):.1f} ms over {len(cycle)} plans; collision frames '
              f'{sum(run.collisions for run in clip_runs)}; min distance '
              f'{min(min(run.min_distance) for run in clip_runs):.3f} m; statuses {dict(status)}; '
              f'cost_ratio median {np.median(ratios):.3f} over {len(ratios)} references')
    return 0


if __name__ == '__main__':
    sys.exit(main())
