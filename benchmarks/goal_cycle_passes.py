"""What a goal cycle's time is made of: the network's passes and the rest (no ROS).

    .venv/bin/python benchmarks/goal_cycle_passes.py [--clips 6] [--budget 0.025] [--out DIR]

``hmp bench``'s goal cycles (the test split's reaching windows, the true wrist
at the end of the horizon as the goal, 30 Hz, a preparation phase after each
cycle, one torch thread), with every encoder pass and every decoder pass
(native kernel, forward and backward) timed where it runs. Each clip's first
``--skip`` cycles (a cold start) are left out. Prints and writes (``--out``)
the cycle p50 / p95, the time outside the network's passes (kinematics, cost,
step, conversions: Python), the sequences of passes a cycle made, and each
pass kind's count and p50. The timing wrappers are this script's own; the
project's code runs as shipped.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros.bench import data as bench_data  # noqa: E402
from hmp_ros.model.native.rollout import NativeRollout  # noqa: E402
from hmp_ros.model.network import MotionNetwork  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.online import OnlinePredictor  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.resources import models_path  # noqa: E402

HORIZON = 30


class PassLog:
    """Times the encoder and the native decoder's passes while installed."""

    def __init__(self):
        self.passes = []           # (kind, batch, seconds) since the last clear()
        self._saved = {}

    def _timed(self, owner, name, kind, batch_of):
        original = getattr(owner, name)
        self._saved[(owner, name)] = original

        def wrapper(this, first, *args, **kwargs):
            start = time.perf_counter()
            out = original(this, first, *args, **kwargs)
            label = kind(args) if callable(kind) else kind
            self.passes.append((label, int(batch_of(first)), time.perf_counter() - start))
            return out
        setattr(owner, name, wrapper)

    def __enter__(self):
        self._timed(MotionNetwork, 'encode', 'encoder', lambda t: t.shape[0])
        # NativeRollout.forward's last argument says whether the backward pass will follow.
        self._timed(NativeRollout, 'forward',
                    lambda args: 'decoder forward (kept for backward)' if args[-1]
                    else 'decoder forward', lambda t: t.shape[0])
        self._timed(NativeRollout, 'backward', 'decoder backward', lambda g: g.shape[0])
        return self

    def __exit__(self, *exc):
        for (owner, name), original in self._saved.items():
            setattr(owner, name, original)

    def clear(self):
        self.passes = []


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=ROOT.parent / 'shared/data/bandai-namco-2')
    parser.add_argument('--clips', type=int, default=6, help='reaching clips (6)')
    parser.add_argument('--cycles', type=int, default=30, help='cycles per clip (30)')
    parser.add_argument('--skip', type=int, default=3, help="each clip's first cycles left out (3)")
    parser.add_argument('--budget', type=float, default=0.025, help='s per solve (0.025)')
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    if predictor.decoder.native is None:
        parser.error('the native rollout kernel did not build here: nothing to time')
    clips = bench_data.reaching_clips(args.data, args.clips, predictor.rate)
    if not clips:
        parser.error(f'{args.data}: no reaching windows in the test split')
    config = OptimizationConfig.default().with_solver(wall_time=args.budget)
    cycle_s, outside_s = [], []
    sequences = collections.Counter()
    by_kind = collections.defaultdict(list)
    with PassLog() as log:
        for n, clip in enumerate(clips):
            online = OnlinePredictor(predictor, human=clip.human, horizon=HORIZON, config=config,
                                     optimise=True, goal_key_point=clip.goal_key_point)
            goals = clip.goal_points()
            done = 0
            for i in range(len(clip) - HORIZON):
                online.add(int(clip.stamps_ns[i]), clip.states[i])
                if i < clip.first_cycle or not online.ready():
                    continue
                online.set_goal(goals[i + HORIZON])
                log.clear()
                start = time.perf_counter()
                online.step()
                elapsed = time.perf_counter() - start
                if done >= args.skip:
                    cycle_s.append(elapsed)
                    outside_s.append(elapsed - sum(t for _, _, t in log.passes))
                    sequences[' + '.join(f'{k} x{b}' for k, b, _ in log.passes)] += 1
                    for kind, batch, t in log.passes:
                        by_kind[(kind, batch)].append(t)
                online.prepare()      # after the cycle, not timed in it (as hmp bench)
                done += 1
                if done >= args.cycles:
                    break
            print(f'[passes] clip {n + 1}/{len(clips)}', file=sys.stderr, flush=True)
    if not cycle_s:
        parser.error('no cycle past the skipped ones')
    ms = lambda v, q: float(np.percentile(v, q) * 1e3)  # noqa: E731
    count = len(cycle_s)
    result = {
        'cycles': count, 'budget_s': args.budget,
        'cycle_p50_ms': ms(cycle_s, 50), 'cycle_p95_ms': ms(cycle_s, 95),
        'outside_passes_p50_ms': ms(outside_s, 50), 'outside_passes_p95_ms': ms(outside_s, 95),
        'sequences': dict(sequences.most_common()),
        'passes': [{'kind': kind, 'batch': batch, 'per_cycle': len(v) / count,
                    'p50_ms': ms(v, 50), 'p95_ms': ms(v, 95)}
                   for (kind, batch), v in sorted(by_kind.items())]}
    lines = [f"{count} goal cycles ({args.budget * 1e3:g} ms a solve): p50 "
             f"{result['cycle_p50_ms']:.1f} ms, p95 {result['cycle_p95_ms']:.1f} ms; outside "
             f"the network's passes p50 {result['outside_passes_p50_ms']:.1f} ms, p95 "
             f"{result['outside_passes_p95_ms']:.1f} ms", '',
             '| pass | batch | per cycle | p50 [ms] | p95 [ms] |', '|---|---|---|---|---|']
    lines += [f"| {p['kind']} | {p['batch']} | {p['per_cycle']:.2f} | {p['p50_ms']:.2f} | "
              f"{p['p95_ms']:.2f} |" for p in result['passes']]
    lines += ['', '| cycles | passes in order |', '|---|---|']
    lines += [f'| {v} | {k or "(none)"} |' for k, v in sequences.most_common()]
    text = '\n'.join(lines)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'passes.json').write_text(json.dumps(result, indent=1) + '\n')
        (args.out / 'passes.md').write_text(
            '`benchmarks/goal_cycle_passes.py ' + ' '.join(argv or sys.argv[1:]) + '`\n\n'
            + text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
