"""The figures of ``bench.json``: percentiles, ratios, the issue's targets, the table."""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

# (key, figure, how it is read from the report, comparison, bound); see targets().
TARGETS = (
    ('goal_p95', 'goal cycles p95 [ms]', ('goal_cycle', 'p95'), '<=', 33.0),
    ('goal_error', 'goal error median [m]', ('goal_cycle', 'goal_error_m_median'), '<=', 0.03),
    ('goal_cost_ratio', 'goal cost_ratio', ('goal_cycle', 'cost_ratio'), '<=', 1.1),
    ('joint_cost_ratio', 'joint cost_ratio', ('joint_cycle', 'cost_ratio'), '<=', 1.1),
    ('joint_p95', 'joint cycles p95 [ms]', ('joint_cycle', 'p95'), '<=', 100.0),
    ('joint_collisions', 'joint collisions [frames]', ('joint_cycle', 'collisions'), '<=', 0),
    ('speedup_goal', 'speedup goal', ('speedup', 'goal'), '>=', 10.0),
    ('speedup_joint', 'speedup joint', ('speedup', 'joint'), '>=', 10.0),
    ('loaded_p95', 'loaded goal p95 / unloaded p95', ('details', 'loaded_p95_ratio'), '<=', 2.0),
    ('predict8_p95', '8 people prediction-only p95 [ms]', ('predict', '8', 'p95'), '<=', 100.0),
)


def finite(value) -> Optional[float]:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def percentiles(values: Sequence[float]) -> Dict[str, Optional[float]]:
    if len(values) == 0:
        return {'p50': None, 'p95': None}
    array = np.asarray(values, dtype=np.float64)
    return {'p50': float(np.percentile(array, 50)), 'p95': float(np.percentile(array, 95))}


def median(values: Sequence[float]) -> Optional[float]:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else None


def ratio(a, b) -> Optional[float]:
    a, b = finite(a), finite(b)
    if a is None or b is None or b <= 0:
        return None
    return a / b


def cost_ratios(pairs: Sequence[tuple]) -> List[float]:
    """Per problem new / reference final cost; a pair with a non-positive or
    non-finite reference cost is left out."""
    out = []
    for new, reference in pairs:
        r = ratio(new, reference)
        if r is not None:
            out.append(r)
    return out


def _lookup(report: Dict[str, Any], path: Sequence[str]):
    value: Any = report
    for key in path:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def targets(report: Dict[str, Any]) -> List[Dict[str, Any]]:
    """The issue's 'done when' figures with this run's values and pass flags
    (``passed`` None where the figure could not be measured)."""
    rows = []
    for key, figure, path, op, bound in TARGETS:
        raw = _lookup(report, path)
        value = raw if isinstance(raw, int) and not isinstance(raw, bool) else finite(raw)
        if value is None:
            passed = None
        elif op == '<=':
            passed = value <= bound
        else:
            passed = value >= bound
        rows.append({'key': key, 'figure': figure, 'value': value, 'target': f'{op} {bound:g}',
                     'passed': passed})
    return rows


def _fmt(value, digits: int = 1) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    value = finite(value)
    if value is None:
        return '-'
    if abs(value) >= 1000:
        return f'{value:.0f}'
    return f'{value:.{digits}f}'


def _pair(d: Dict[str, Any], digits: int = 1) -> str:
    return f'{_fmt(d.get("p50"), digits)} / {_fmt(d.get("p95"), digits)}'


def format_table(report: Dict[str, Any]) -> str:
    """The printed table: the measured figures, then the targets with pass/fail."""
    d = report.get('details', {})
    counts = d.get('counts', {})
    lim = d.get('limit', {})
    paper = report.get('paper_size', {})
    rows = [('figure', 'value', 'n')]
    for people in ('1', '4', '8'):
        rows.append((f'predict {people} {"person" if people == "1" else "people"} p50 / p95 [ms]',
                     _pair(report['predict'][people]), str(counts.get(f'predict_{people}', ''))))
    g = report['goal_cycle']
    rows += [
        ('goal cycle p50 / p95 [ms] (predict + solve)', _pair(g), str(counts.get('goal_cycles', ''))),
        ('  of which solve p50 / p95 [ms]', _pair(d.get('goal_solve_ms', {})), ''),
        ('  linearising in the cycle [share of cycles]',
         _fmt(1 - d['goal_cycles_without_linearisation'], 3)
         if d.get('goal_cycles_without_linearisation') is not None else 'n/a', ''),
        ('  preparations after publishing p50 / p95 [ms]', _pair(d.get('goal_prepare_ms', {})),
         str(d.get('goal_preparations', ''))),
        ('  compute per frame p50 / p95 [ms] (+ preparation)',
         _pair(d.get('goal_compute_per_frame_ms', {})), ''),
        ('goal error median [m] (published)', _fmt(g['goal_error_m_median'], 4),
         str(counts.get('goal_cycles', ''))),
        ('goal cost_ratio (GN online / L-BFGS), median', _fmt(g['cost_ratio'], 3),
         str(counts.get('goal_references', ''))),
        ('reference goal solve [ms] (L-BFGS, median)', _fmt(report['reference']['goal_ms']),
         str(counts.get('goal_references', ''))),
        ('speedup goal (reference / GN solve p50)', _fmt(report['speedup']['goal'], 2), ''),
    ]
    j = report['joint_cycle']
    rows += [
        ('joint cycle p50 / p95 [ms] (predict + solve)', _pair(j), str(counts.get('joint_cycles', ''))),
        ('joint collisions [frames, summed]', str(j['collisions']), str(counts.get('joint_clips', ''))),
        ('joint cost_ratio (GN online / L-BFGS), median', _fmt(j['cost_ratio'], 3),
         str(counts.get('joint_references', ''))),
        ('reference joint solve [ms] (L-BFGS, median)', _fmt(report['reference']['joint_ms']),
         str(counts.get('joint_references', ''))),
        ('speedup joint (reference / GN solve p50)', _fmt(report['speedup']['joint'], 2), ''),
        ('loaded goal cycle p50 / p95 [ms]', _pair(report['loaded']['goal_cycle']),
         str(counts.get('loaded_cycles', ''))),
        ('loaded p95 / unloaded p95', _fmt(d.get('loaded_p95_ratio'), 2), ''),
        ('limit_fraction (achieved / measured GFLOP/s)',
         f'{_fmt(report["limit_fraction"], 3)} ({_fmt(lim.get("achieved_gflops"), 2)} / '
         f'{_fmt(lim.get("measured_gflops"), 2)})', ''),
    ]
    if paper:
        rows += [
            (f'paper size {paper.get("network", "")} ({paper.get("device", "")}) predict p50 / p95 [ms]',
             _pair(paper.get('predict', {})), str(paper.get('predict_cycles', ''))),
            (f'paper size goal solve p50 / p95 [ms]', _pair(paper.get('goal_solve', {})),
             str(paper.get('goal_cycles', ''))),
        ]
    width = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [f'hmp bench: device {report["device"]}, {report["threads"]} torch thread(s)']
    for n, row in enumerate(rows):
        lines.append('  '.join(c.ljust(w) for c, w in zip(row, width)).rstrip())
        if n == 0:
            lines.append('  '.join('-' * w for w in width))
    lines.append('')
    trows = [('target', 'value', 'bound', 'result')]
    for t in report.get('targets', []):
        result = 'n/a' if t['passed'] is None else ('PASS' if t['passed'] else 'FAIL')
        trows.append((t['figure'], _fmt(t['value'], 3), t['target'], result))
    lines.append('targets (issue 8):')
    width = [max(len(r[i]) for r in trows) for i in range(4)]
    for n, row in enumerate(trows):
        lines.append('  '.join(c.ljust(w) for c, w in zip(row, width)).rstrip())
        if n == 0:
            lines.append('  '.join('-' * w for w in width))
    return '\n'.join(lines)
