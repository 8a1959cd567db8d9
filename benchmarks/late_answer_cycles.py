"""Goal cycles that owe late frames, by late answer mode, side by side (no ROS).

The probe's set-up driven without the node: the shipped test-split walks
(each after 1.5 s of its first frame), the true wrist one second ahead as the
goal, a goal cycle every ``--stride`` frames (a node whose cycle takes that
many periods), and the frames in between owed to the next cycle
(:meth:`OnlinePredictor.step_with_late`). Each clip runs once per mode, the
modes alternating clip by clip, so a slow spell of the machine hits both.

    .venv/bin/python benchmarks/late_answer_cycles.py [--stride 3] [--clips 3]

Prints, per mode, the cycle's prediction and solve times (p50 / p95) and the
end-of-horizon wrist to goal distance of the cycles' answers and of the late
ones (each late answer to its own frame's goal, as the probe measures).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros import dataset  # noqa: E402
from hmp_ros.late_answers import LATE_ANSWER_MODES  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.online import OnlinePredictor  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402
from hmp_ros.sample_bags import shipped_walking_bags  # noqa: E402
from hmp_ros.skeleton import KEY_POINT_INDEX  # noqa: E402

LEAD = 45          # frames of the first state before each clip, as the probe plays it
HORIZON = 30


def run_clip(predictor, motion, mode: str, stride: int, budget: float, out: dict) -> None:
    wrist = KEY_POINT_INDEX['rWrist']
    states = np.concatenate((np.repeat(motion.states[:1], LEAD, 0), motion.states))
    truth = motion.model.key_points(states)[:, wrist]
    stamps = np.round(np.arange(len(states)) * 1e9 / motion.rate).astype(np.int64)
    goal_of = {int(stamps[i]): truth[i + HORIZON] for i in range(len(states) - HORIZON)}
    config = OptimizationConfig.default().with_solver(wall_time=budget)
    online = OnlinePredictor(predictor, human=motion.model, horizon=HORIZON, config=config,
                             optimise=True, late_answer_mode=mode)
    last = None
    for i in range(len(states) - HORIZON):
        online.add(int(stamps[i]), states[i])
        if not online.ready() or (last is not None and i - last < stride):
            continue
        owed = [] if last is None else [int(s) for s in stamps[last + 1:i]]
        online.set_goal(truth[i + HORIZON])
        prediction, late = online.step_with_late(None, owed)
        last = i
        if i < LEAD:
            continue
        out['predict_ms'].append(prediction.predict_time * 1e3)
        out['solve_ms'].append(prediction.solve_time * 1e3)
        out['cycle_error'].append(float(prediction.goal_error))
        for answer in late:
            end = answer.key_points[-1, wrist]
            out['late_error'].append(float(np.linalg.norm(end - goal_of[answer.last_stamp_ns])))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--stride', type=int, default=3,
                        help='frames per goal cycle (the frames between are owed)')
    parser.add_argument('--clips', type=int, default=3)
    parser.add_argument('--budget', type=float, default=1 / 60,
                        help="solve wall time, s (the node's half period at 30 Hz)")
    args = parser.parse_args(argv)
    if args.stride < 1:
        parser.error('--stride must be at least 1')
    torch.set_num_threads(1)
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    motions = dataset.load_motions(shipped_walking_bags()[:args.clips], split='all',
                                   progress=False)
    results = {mode: {k: [] for k in ('predict_ms', 'solve_ms', 'cycle_error', 'late_error')}
               for mode in LATE_ANSWER_MODES}
    for n, motion in enumerate(motions):
        order = LATE_ANSWER_MODES if n % 2 == 0 else LATE_ANSWER_MODES[::-1]
        for mode in order:
            run_clip(predictor, motion, mode, args.stride, args.budget, results[mode])
        print(f'clip {n + 1}/{len(motions)} done', file=sys.stderr, flush=True)

    def pct(values, q, scale=1.0):
        return np.percentile(values, q) * scale if len(values) else float('nan')

    print(f'goal cycles every {args.stride} frames, {args.budget * 1e3:.1f} ms solves, '
          f'{len(motions)} walks, 1 torch thread')
    for mode, r in results.items():
        print(f'  {mode:12s} predict {pct(r["predict_ms"], 50):5.1f} / '
              f'{pct(r["predict_ms"], 95):5.1f} ms'
              f'  solve {pct(r["solve_ms"], 50):5.1f} / {pct(r["solve_ms"], 95):5.1f} ms'
              f'  cycle answers {pct(r["cycle_error"], 50, 100):.2f} cm'
              f'  late answers {pct(r["late_error"], 50, 100):.2f} cm (n {len(r["late_error"])})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
