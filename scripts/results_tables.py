#!/usr/bin/env python3
"""Markdown tables of experiment reports (the README's and the model card's).

    scripts/results_tables.py docs/results/forecast/report.json [...]

Per report: one row per method and error kind (body (b), wrist (w)), one
column per horizon, metres; then the ratios the README quotes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def table(report: dict) -> str:
    horizons = [f'{h:g}' for h in report['horizons_ms']]
    lines = ['| ms | ' + ' | '.join(horizons) + ' |', '|---|' + '---|' * len(horizons)]
    for kind, tag in (('body', 'b'), ('wrist', 'w')):
        for name, rows in report['methods'].items():
            if kind in rows:
                lines.append(f'| {name} ({tag}) | ' + ' | '.join(f'{v:.3f}' for v in rows[kind])
                             + ' |')
    methods = report['methods']
    body = {k: v['body'] for k, v in methods.items() if 'body' in v}
    notes = []
    if 'network' in body and 'zero_velocity' in body:
        notes.append(f"network / zero velocity at {horizons[-1]} ms: "
                     f"{body['network'][-1] / body['zero_velocity'][-1]:.3f}")
    if 'network' in body and 'constant_velocity' in body:
        below = all(n < c for n, c in zip(body['network'], body['constant_velocity']))
        notes.append(f"network below constant velocity at every horizon: {below}; first "
                     f"horizon network / constant velocity "
                     f"{body['network'][0] / body['constant_velocity'][0]:.3f}")
    if 'optimized_goal' in body and 'network' in body:
        notes.append(f"optimized_goal / network at {horizons[-1]} ms: "
                     f"{body['optimized_goal'][-1] / body['network'][-1]:.3f}")
    return '\n'.join(lines) + '\n\n' + '\n'.join(f'- {n}' for n in notes)


def main() -> int:
    for path in sys.argv[1:]:
        report = json.loads(Path(path).read_text())
        print(f"## {report.get('experiment', path)} ({report.get('n_windows')} windows, "
              f"{path})\n")
        print(table(report))
        print()
    return 0


if __name__ == '__main__':
    sys.exit(main())
