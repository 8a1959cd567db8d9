"""Top views of experiment trajectories, readable at a glance.

One panel per window (at most six): ground truth grey, the network
prediction blue, the optimised prediction green, the robot orange,
obstacles red; circles mark where each path starts, crosses where it ends.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

import numpy as np

from ..skeleton import KEY_POINT_INDEX

_COLORS = {'truth': '0.45', 'network': 'tab:blue', 'optimized_goal': 'tab:green',
           'optimized_goal_obstacle': 'tab:purple', 'without_joint': 'tab:blue',
           'with_joint': 'tab:green', 'robot': 'tab:orange', 'zero_velocity': 'tab:brown',
           'interpolation': 'tab:olive'}
_PANELS = 6


def _path(ax, xy, color, label, style='-'):
    ax.plot(xy[:, 0], xy[:, 1], style, color=color, label=label, lw=1.6)
    ax.plot(*xy[0], 'o', color=color, ms=4)
    ax.plot(*xy[-1], 'x', color=color, ms=6, mew=2)


def _pick(count: int) -> List[int]:
    return sorted(set(np.linspace(0, count - 1, min(count, _PANELS)).round().astype(int)))


def plot_top_views(experiment: str, details: Dict, out_dir: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    if experiment == 'crossing':
        items = details['trajectories']
    else:
        items = details['windows']
    chosen = _pick(len(items))
    cols = min(3, len(chosen))
    rows = int(np.ceil(len(chosen) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.0 * rows), squeeze=False)
    for ax in axes.flat[len(chosen):]:
        ax.axis('off')
    for ax, i in zip(axes.flat, chosen):
        if experiment == 'crossing':
            record = items[i]
            window = record['window']
            joint = KEY_POINT_INDEX['pelvis']
            _path(ax, window.truth_points[:, joint, :2], _COLORS['truth'], 'ground truth')
            for key, style in (('without_joint', '--'), ('with_joint', '-')):
                out = record[key]
                label = key.replace('_', ' ')
                _path(ax, out['human_points'][:, joint, :2], _COLORS[key], f'human, {label}', style)
                _path(ax, out['robot_points'][:, :2], _COLORS['robot'], f'robot, {label}', style)
            title = (f'{window.motion.name}\nmin distance {record["without_joint"]["min_distance"]:.2f}'
                     f' -> {record["with_joint"]["min_distance"]:.2f} m')
        else:
            window = items[i]
            joint = KEY_POINT_INDEX[window.wrist if experiment == 'reaching' else 'pelvis']
            _path(ax, window.truth_points[:, joint, :2], _COLORS['truth'], 'ground truth')
            for name, points in details['points'].items():
                if name in ('zero_velocity', 'interpolation'):
                    continue
                _path(ax, points[i][:, joint, :2], _COLORS.get(name, None), name.replace('_', ' '))
            if experiment == 'obstacle':
                for primitive in details['scenes'][i]:
                    ax.add_patch(Circle(primitive.center[:2], primitive.radius, color='tab:red',
                                        alpha=0.3, label='obstacle'))
            which = 'wrist' if experiment == 'reaching' else 'pelvis'
            title = f'{window.motion.name}\n{which}, top view'
        ax.set_title(title, fontsize=8)
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
        ax.set_xlabel('x [m]', fontsize=8)
        ax.set_ylabel('y [m]', fontsize=8)
        ax.tick_params(labelsize=7)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    fig.legend(unique.values(), unique.keys(), loc='lower center', ncol=min(4, len(unique)),
               fontsize=8, frameon=False)
    fig.suptitle(f'{experiment}: top views (o start, x end)')
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    path = Path(out_dir) / f'{experiment}_top_view.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
