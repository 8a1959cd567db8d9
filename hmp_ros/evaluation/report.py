"""Tables in the paper's layout, ``report.json`` and plots of an experiment."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List

ROWS = (('body', 'b'), ('wrist', 'w'))


def format_table(report: Dict[str, Any]) -> str:
    """The per-horizon table: one row per method and error kind, metres."""
    horizons = report['horizons_ms']
    methods = report['methods']
    labels = [f'{name} ({short})' for key, short in ROWS for name in methods
              if key in methods[name]]
    width = max([len('ms')] + [len(label) for label in labels])
    cells = [f'{h:g}' for h in horizons]
    cell_width = max(6, max(len(c) for c in cells))
    lines = [f'{"ms":>{width}} | ' + ' | '.join(f'{c:>{cell_width}}' for c in cells)]
    lines.append('-' * len(lines[0]))
    for key, short in ROWS:
        for name, rows in methods.items():
            if key not in rows:
                continue
            values = ' | '.join(f'{v:>{cell_width}.3f}' for v in rows[key])
            lines.append(f'{name + f" ({short})":>{width}} | {values}')
        if key == 'body':
            lines.append('-' * len(lines[0]))
    return '\n'.join(lines)


def format_markdown(report: Dict[str, Any]) -> str:
    horizons = report['horizons_ms']
    lines = ['| ms | ' + ' | '.join(f'{h:g}' for h in horizons) + ' |',
             '|---|' + '---|' * len(horizons)]
    for key, short in ROWS:
        for name, rows in report['methods'].items():
            if key in rows:
                lines.append(f'| {name} ({short}) | '
                             + ' | '.join(f'{v:.3f}' for v in rows[key]) + ' |')
    return '\n'.join(lines)


def write_report(report: Dict[str, Any], out_dir: Path) -> List[Path]:
    """Write ``report.json`` and the error plots; return the written paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / 'report.json']
    written[0].write_text(json.dumps(report, indent=2) + '\n')
    written += plot_errors(report, out_dir)
    return written


def plot_errors(report: Dict[str, Any], out_dir: Path) -> List[Path]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    paths = []
    for key, short in ROWS:
        methods = {n: r[key] for n, r in report['methods'].items() if key in r}
        if not methods:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for name, values in methods.items():
            ax.plot(report['horizons_ms'], values, marker='o', label=name)
        what = 'sum over 9 key joints' if key == 'body' else 'goal-directed wrist'
        ax.set_xlabel('prediction horizon [ms]')
        ax.set_ylabel(f'mean error, {what} [m]')
        ax.set_title(f'{report["experiment"]}: {key} error ({report["n_windows"]} windows)')
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / f'{key}_error.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
