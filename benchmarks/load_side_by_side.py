#!/usr/bin/env python3
"""The load run of two versions of the node, interleaved, for side-by-side figures.

    .venv/bin/python benchmarks/load_side_by_side.py --base 0c5c3d1 --out docs/results/load/side_by_side

The machine's speed drifts over minutes, so one version's load run against
another's from an hour before says little. This runs ``python -m
hmp_ros_nodes.soak --duration D --load 2`` alternately from a checkout of
``--base`` (a git worktree in a temporary directory) and from this tree,
``--runs`` times each, and computes every figure the same way for both from
the runs' ``latency_samples`` (frames sent after the soak's warm-up), so that
an older soak's own summary (which counted the warm-up) does not matter.
Writes each run's ``soak.json`` as ``<version>_<i>.json``, ``summary.json``
and ``README.md`` to ``--out``. Nothing else should run meanwhile.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Dict, List

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hmp_ros_nodes.soak import WARM_UP_S  # noqa: E402  (this tree's: one rule for both)

ROS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}


def run_soak(tree: Path, out: Path, duration: float, load: int, domain: int) -> Dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), **ROS_ENV)
    env.pop('PYTHONPATH', None)
    with tempfile.TemporaryDirectory() as tmp:
        # cwd = the tree: `python -m` puts it first on sys.path, for the soak and its node.
        subprocess.run([sys.executable, '-m', 'hmp_ros_nodes.soak', '--duration', str(duration),
                        '--load', str(load), '--out', tmp], cwd=tree, env=env, check=True,
                       stdout=subprocess.DEVNULL)
        figures = json.loads((Path(tmp) / 'soak.json').read_text())
    (out).write_text(json.dumps(figures, indent=1))
    return figures


def figures_of(run: Dict) -> Dict[str, float]:
    samples = np.asarray(run['latency_samples'], dtype=np.float64).reshape(-1, 2)
    latency = samples[samples[:, 0] >= WARM_UP_S, 1]
    out = {'frames': int(latency.size), 'missed_cycles': int(run['missed_cycles']),
           'cycles': int(run['cycles'])}
    for q in (50, 95, 99):
        out[f'latency_p{q}_ms'] = float(np.percentile(latency, q))
    out['latency_max_ms'] = float(latency.max())
    plan = run.get('plan_latency_ms')
    if plan and plan.get('n'):
        out.update({f'plan_latency_p{q}_ms': float(plan[f'p{q}']) for q in (50, 95, 99)})
    tick = run.get('cycle_time_ms') or {}
    if tick.get('n'):
        out['tick_p50_ms'], out['tick_p95_ms'] = float(tick['p50']), float(tick['p95'])
    return out


def table(rows: Dict[str, List[Dict[str, float]]]) -> str:
    keys = [('latency p50 / p95 / p99 / max [ms]', ('latency_p50_ms', 'latency_p95_ms',
                                                    'latency_p99_ms', 'latency_max_ms')),
            ('plan latency p50 / p95 / p99 [ms]', ('plan_latency_p50_ms', 'plan_latency_p95_ms',
                                                   'plan_latency_p99_ms')),
            ('node tick p50 / p95 [ms]', ('tick_p50_ms', 'tick_p95_ms')),
            ('missed cycles', ('missed_cycles', 'cycles'))]
    lines = ['| run | ' + ' | '.join(k for k, _ in keys) + ' |', '|---' * (len(keys) + 1) + '|']
    for version, runs in rows.items():
        for i, f in enumerate(runs, 1):
            cells = []
            for _, fields in keys:
                values = [f.get(k) for k in fields]
                cells.append('n/a' if any(v is None for v in values) else
                             ' / '.join(f'{v:.0f}' for v in values))
            lines.append(f'| {version} {i} | ' + ' | '.join(cells) + ' |')
    ratios = []
    for k in ('latency_p50_ms', 'latency_p95_ms', 'latency_p99_ms'):
        base = np.median([f[k] for f in rows['base']])
        new = np.median([f[k] for f in rows['this']])
        ratios.append(f'{k[8:11]} {new / base:.2f}')
    return '\n'.join(lines) + '\n\nthis / base, medians over the runs: ' + ', '.join(ratios)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--base', required=True, help='git revision to compare against')
    parser.add_argument('--runs', type=int, default=3, help='runs of each version (3)')
    parser.add_argument('--duration', type=float, default=60.0, help='seconds per run (60)')
    parser.add_argument('--load', type=int, default=2, help='CPU-bound processes beside (2)')
    parser.add_argument('--domain', type=int, default=57, help='ROS_DOMAIN_ID of the runs (57)')
    parser.add_argument('--out', type=Path, required=True)
    args = parser.parse_args(argv)
    if args.runs < 1 or args.duration <= WARM_UP_S:
        parser.error(f'--runs must be >= 1 and --duration longer than {WARM_UP_S:g} s')
    args.out.mkdir(parents=True, exist_ok=True)
    rows: Dict[str, List[Dict[str, float]]] = {'base': [], 'this': []}
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = Path(tmp) / 'base'
        subprocess.run(['git', 'worktree', 'add', '--detach', '-f', str(base_tree), args.base],
                       cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        try:
            for i in range(1, args.runs + 1):
                for version, tree in (('base', base_tree), ('this', ROOT)):
                    print(f'[load] {version} run {i}/{args.runs}', file=sys.stderr, flush=True)
                    run = run_soak(tree, args.out / f'{version}_{i}.json', args.duration,
                                   args.load, args.domain)
                    rows[version].append(figures_of(run))
        finally:
            subprocess.run(['git', 'worktree', 'remove', '--force', str(base_tree)], cwd=ROOT,
                           check=False)
    text = table(rows)
    print(text)
    (args.out / 'summary.json').write_text(json.dumps({'base': args.base, 'runs': rows,
                                                       'duration_s': args.duration,
                                                       'load_processes': args.load}, indent=1))
    (args.out / 'README.md').write_text(
        f'# Load runs side by side\n\n`benchmarks/load_side_by_side.py --base {args.base} '
        f'--runs {args.runs} --duration {args.duration:g} --load {args.load}`: base and this '
        f'tree alternately, {args.load} CPU-bound processes beside, latency from the end of '
        'the warm-up on.\n\n' + text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
