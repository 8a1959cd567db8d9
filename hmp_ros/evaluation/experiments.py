"""The optimising experiments of the seed paper on our data (``evaluation.md``).

* ``reaching`` (Table I): raise-up clips, one window each whose observed
  second ends at the raise onset; the goal is the true wrist position at the
  last predicted frame.
* ``obstacle`` (Table II): walking clips, 1 s observed and 2 s predicted,
  goal on the base; a sphere is placed where the goal-only prediction passes
  and the ground truth keeps clear of it.
* ``crossing``: walking clips, 4 s predicted, a mobile robot whose straight
  path crosses the human's; human and robot planned with and without the
  human-robot objective.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from ..dataset import Motion, pad_start
from ..skeleton import KEY_POINT_INDEX
from . import baselines
from .metrics import horizon_errors, horizon_frames, key_point_distances

OBSERVED = 30
REACHING_HORIZONS_MS = (125, 250, 375, 500, 625, 750, 875, 1000)
OBSTACLE_HORIZONS_MS = (250, 500, 750, 1000, 1250, 1500, 1750, 2000)
CROSSING_HORIZONS_MS = (500, 1000, 1500, 2000, 2500, 3000, 3500, 4000)
ONSET_RISE = 0.05           # m above the starting wrist height: the raise onset
OBSTACLE_MARGIN = 0.05      # m the ground truth keeps clear of the obstacle surface
OBSTACLE_RADIUS = (0.05, 0.25)  # m, smallest and largest sphere placed
WALKING = ('walk', 'walk-turn-left', 'walk-turn-right')


class Window:
    """One scored trajectory: observed exp-maps, ground-truth future, model."""

    def __init__(self, motion: Motion, sequence: np.ndarray, start: int, horizon: int,
                 wrist: str = 'rWrist'):
        self.motion = motion
        self.observed = sequence[start:start + OBSERVED]
        self.future = sequence[start + OBSERVED:start + OBSERVED + horizon]
        self.wrist = wrist
        self.start = start
        with torch.no_grad():
            self.truth_points = self.points(self.future)
            self.last_points = self.points(self.observed[-1:])[0]

    def points(self, states) -> np.ndarray:
        tensor = torch.as_tensor(np.asarray(states, dtype=np.float64))
        return self.motion.model.torch_key_points(tensor, 'expmap').numpy()

    def key_points_fn(self) -> Callable[[torch.Tensor], torch.Tensor]:
        model = self.motion.model
        return lambda states: model.torch_key_points(states, 'expmap')


# ---------------------------------------------------------------- windows
def reaching_windows(motions: Sequence[Motion], horizon: int = 30) -> List[Window]:
    windows = []
    for motion in motions:
        if not motion.content.startswith('raise-up'):
            continue
        wrist = 'lWrist' if motion.content == 'raise-up-left-hand' else 'rWrist'
        height = motion.model.key_points(motion.states)[:, KEY_POINT_INDEX[wrist], 2]
        above = np.flatnonzero(height > height[0] + ONSET_RISE)
        if len(above) == 0:
            continue
        onset = int(above[0])
        # The observed second ends at the onset; before the clip the person stands still.
        pad = max(0, OBSERVED - 1 - onset)
        sequence = pad_start(motion.expmap, len(motion.expmap) + pad)
        start = onset + pad - (OBSERVED - 1)
        if start + OBSERVED + horizon <= len(sequence):
            windows.append(Window(motion, sequence, start, horizon, wrist))
    return windows


def walking_windows(motions: Sequence[Motion], horizon: int, stride: int,
                    contents: Sequence[str] = WALKING, first: int = 0) -> List[Window]:
    windows = []
    for motion in motions:
        if motion.content not in contents:
            continue
        for start in range(first, len(motion) - OBSERVED - horizon + 1, stride):
            windows.append(Window(motion, motion.expmap, start, horizon))
    return windows


# --------------------------------------------------------------- helpers
def _rollout(predictor, window: Window, horizon: int):
    history = torch.as_tensor(window.observed, dtype=torch.float64)

    def rollout(delta: torch.Tensor) -> torch.Tensor:
        return predictor.predict(history, horizon, delta).to(delta.dtype)

    return rollout


def _network(predictor, windows: Sequence[Window], horizon: int) -> List[np.ndarray]:
    history = np.stack([w.observed for w in windows])
    out = []
    for start in range(0, len(history), 256):
        with torch.no_grad():
            out.append(predictor.predict(history[start:start + 256], horizon)
                       .double().cpu().numpy())
    return list(np.concatenate(out))


def _scores(windows: Sequence[Window], predictions: Dict[str, List[np.ndarray]],
            frames: np.ndarray, rows: Dict[str, Tuple[str, ...]]) -> Dict[str, Dict[str, list]]:
    truth = np.stack([w.truth_points for w in windows])
    wrists = np.array([KEY_POINT_INDEX[w.wrist] for w in windows])
    scores = {}
    for name, points in predictions.items():
        dist = key_point_distances(np.stack(points), truth)
        scores[name] = horizon_errors(dist, frames, wrist=wrists, rows=rows.get(name, ('body', 'wrist')))
    return scores


def _progress(items, desc: str):
    from tqdm import tqdm
    return tqdm(items, desc=desc, unit='window', file=sys.stderr, leave=False)


def _limit(windows: List[Window], most: Optional[int]) -> List[Window]:
    if most is None or len(windows) <= most:
        return windows
    # Evenly spread over the list (clips are sorted by content and style).
    keep = np.linspace(0, len(windows) - 1, most).round().astype(int)
    return [windows[i] for i in keep]


def _base(name: str, horizons_ms, windows: Sequence[Window]) -> Dict[str, Any]:
    return {'experiment': name, 'horizons_ms': [float(h) for h in horizons_ms],
            'n_windows': len(windows),
            'files': sorted({w.motion.name for w in windows})}


# ------------------------------------------------------------ experiments
BATCH = 64   # windows optimised together (see hmp_ros.optim.batch)


def _optimise(predictor, windows: Sequence[Window], horizon: int, config, goals, goal_index,
              scenes=None, init=None):
    """Optimised states (list of (T, 66)), deltas and per-batch solver summaries."""
    from ..optim.batch import BatchHumanProblem, batch_key_points, chunks
    from ..optim.problem import observed_base_travel

    states, deltas, runs = [], [], []
    for part in chunks(len(windows), BATCH):
        group = windows[part]
        history = torch.as_tensor(np.stack([w.observed for w in group]), dtype=torch.float64)

        def rollout(delta, history=history):
            return predictor.predict(history, horizon, delta)

        problem = BatchHumanProblem(
            config, rollout, batch_key_points(np.stack([w.motion.model.offset_array for w in group])),
            horizon, np.asarray(goals)[part], np.asarray(goal_index)[part],
            start_points=np.stack([w.last_points for w in group]),
            scenes=None if scenes is None else scenes[part],
            dtype=torch.float64, base_travel=observed_base_travel(history.numpy()))
        result = problem.solve(None if init is None else init[part])
        states += list(result.states.numpy())
        deltas.append(result.delta)
        runs.append(result)
    return states, torch.cat(deltas), runs


def reaching(predictor, motions, config, max_windows=None) -> Tuple[Dict, Dict]:
    from ..optim.experiments import interpolation_baseline

    horizon = 30
    windows = _limit(reaching_windows(motions, horizon), max_windows)
    if not windows:
        raise ValueError('reaching needs raise-up-* clips with a raise (none in the data)')
    network = _network(predictor, windows, horizon)
    zero = baselines.zero_velocity(np.stack([w.observed for w in windows]), horizon)
    index = np.array([KEY_POINT_INDEX[w.wrist] for w in windows])
    goals = np.stack([w.truth_points[-1, i] for w, i in zip(windows, index)])
    optimised, _, runs = _optimise(predictor, windows, horizon, config, goals, index)
    interpolation = []
    for window, i, goal in zip(windows, index, goals):
        # Only the wrist is interpolated; the other key points are not scored.
        points = np.full_like(window.truth_points, np.nan)
        points[:, i] = interpolation_baseline(window.last_points[i], goal, horizon)
        interpolation.append(points)
    points = {'zero_velocity': [window.points(z) for window, z in zip(windows, zero)],
              'network': [w.points(s) for w, s in zip(windows, network)],
              'optimized_goal': [w.points(s) for w, s in zip(windows, optimised)],
              'interpolation': interpolation}
    report = _base('reaching', REACHING_HORIZONS_MS, windows)
    report['methods'] = _scores(windows, points, horizon_frames(REACHING_HORIZONS_MS, 30.0),
                                {'interpolation': ('wrist',)})
    report['solver'] = _solver_summary(runs, len(windows))
    return report, {'windows': windows, 'points': points}


def _obstacle_for(window: Window, predicted_points: np.ndarray):
    """A sphere where the prediction passes, clear of the ground truth."""
    truth = window.truth_points.reshape(-1, 3)
    candidates = predicted_points[len(predicted_points) // 4:].reshape(-1, 3)
    clearance = np.linalg.norm(candidates[:, None] - truth[None], axis=-1).min(axis=1)
    best = int(clearance.argmax())
    radius = min(OBSTACLE_RADIUS[1], clearance[best] - OBSTACLE_MARGIN)
    if radius < OBSTACLE_RADIUS[0]:
        return None
    return candidates[best], float(radius)


def obstacle(predictor, motions, config, max_windows=None, stride=45) -> Tuple[Dict, Dict]:
    from ..scene.primitives import Scene, Sphere

    horizon = 60
    windows = _limit(walking_windows(motions, horizon, stride), max_windows)
    if not windows:
        raise ValueError('obstacle needs walk / walk-turn clips of at least 3 s')
    pelvis = KEY_POINT_INDEX['pelvis']
    goals = np.stack([w.truth_points[-1, pelvis] for w in windows])
    index = np.full(len(windows), pelvis)
    goal_only, goal_delta, runs = _optimise(predictor, windows, horizon, config, goals, index)
    goal_points = [w.points(s) for w, s in zip(windows, goal_only)]
    placed = [_obstacle_for(w, p) for w, p in zip(windows, goal_points)]
    keep = [i for i, p in enumerate(placed) if p is not None]
    if not keep:
        raise ValueError('no window left room for an obstacle beside the ground truth')
    kept = [windows[i] for i in keep]
    scenes = np.empty(len(keep), dtype=object)
    scenes[:] = [Scene([Sphere(center=placed[i][0], radius=placed[i][1])]) for i in keep]
    with_obstacle, _, runs_o = _optimise(predictor, kept, horizon, config, goals[keep],
                                         index[keep], scenes=scenes, init=goal_delta[keep])
    network = _network(predictor, kept, horizon)
    points = {'network': [w.points(s) for w, s in zip(kept, network)],
              'optimized_goal': [goal_points[i] for i in keep],
              'optimized_goal_obstacle': [w.points(s) for w, s in zip(kept, with_obstacle)]}
    report = _base('obstacle', OBSTACLE_HORIZONS_MS, kept)
    report['methods'] = _scores(kept, points, horizon_frames(OBSTACLE_HORIZONS_MS, 30.0),
                                {name: ('body',) for name in points})
    report['collision_fraction'] = {
        name: float(np.mean([_inside(scene, p) for scene, p in zip(scenes, pts)]))
        for name, pts in points.items()}
    report['windows_without_room'] = len(windows) - len(kept)
    report['obstacle'] = {'margin_m': OBSTACLE_MARGIN, 'radius_m': list(OBSTACLE_RADIUS),
                          'spheres': [{'center': placed[i][0].tolist(), 'radius': placed[i][1]}
                                      for i in keep]}
    report['solver'] = _solver_summary(runs + runs_o, len(windows) + len(kept))
    return report, {'windows': kept, 'points': points, 'scenes': list(scenes)}


def _inside(scene, points: np.ndarray) -> float:
    with torch.no_grad():
        sdf = scene.sdf(torch.as_tensor(points.reshape(-1, 3), dtype=torch.float64))
    return float((sdf.numpy() < 0).mean())


def crossing(predictor, motions, config, max_windows=None) -> Tuple[Dict, Dict]:
    from ..optim.experiments import crossing_robot_task, plan_crossing
    from ..resources import config_path
    from ..robot.model import RobotModel

    horizon = 120
    windows = _limit(walking_windows(motions, horizon, stride=10 ** 6, contents=('walk',),
                                     first=OBSERVED), max_windows)
    if not windows:
        raise ValueError('crossing needs walk clips of at least 6 s')
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    pelvis = KEY_POINT_INDEX['pelvis']
    results = {'with_joint': [], 'without_joint': []}
    trajectories = []
    for window in _progress(windows, 'crossing'):
        goal = window.truth_points[-1, pelvis, :2]
        start_xy, goal_xy = crossing_robot_task(window.truth_points[:, pelvis], horizon)
        heading = np.arctan2(*(goal_xy - start_xy)[::-1])
        robot_start = np.array([start_xy[0], start_xy[1], heading])   # x, y, yaw
        rollout = predictor.prepare(window.observed)
        record = {'window': window, 'robot_start': start_xy, 'robot_goal': goal_xy}
        for key, joint in (('without_joint', False), ('with_joint', True)):
            out = plan_crossing(rollout, window.key_points_fn(), goal, robot, robot_start,
                                goal_xy, horizon, config, joint=joint,
                                current_state=window.observed[-1], dtype=torch.float64)
            results[key].append(out)
            record[key] = out
        trajectories.append(record)
    report = _base('crossing', CROSSING_HORIZONS_MS, windows)
    frames = horizon_frames(CROSSING_HORIZONS_MS, 30.0)
    report['methods'] = _scores(windows, {
        key: [r['human_points'] for r in rs] for key, rs in results.items()}, frames,
        {key: ('body',) for key in results})
    report['crossing'] = {key: _crossing_summary(rs) for key, rs in results.items()}
    report['safety_distance'] = config.safety_distance
    report['solver'] = _solver_summary([r['result'] for rs in results.values() for r in rs])
    return report, {'trajectories': trajectories}


_CROSSING_KEYS = ('min_distance', 'human_path_increase', 'robot_path_increase',
                  'human_goal_error', 'robot_goal_error')


def _crossing_summary(results: List[Dict]) -> Dict[str, Any]:
    summary = {'windows': len(results), 'collisions': int(sum(r['collision'] for r in results))}
    for key in _CROSSING_KEYS:
        summary[key] = float(np.mean([r[key] for r in results]))
    return summary


def _solver_summary(results, windows: Optional[int] = None) -> Dict[str, Any]:
    """Solver statistics; ``results`` are SolveResults or BatchResults."""
    if not results:
        return {}
    fell_back = sum(int(np.sum(r.fell_back)) for r in results)
    return {'solves': len(results), 'windows': windows if windows is not None else len(results),
            'windows_fell_back': fell_back,
            'mean_iterations': float(np.mean([r.iterations for r in results])),
            'total_wall_time_s': float(np.sum([r.wall_time for r in results]))}


EXPERIMENTS = {'reaching': reaching, 'obstacle': obstacle, 'crossing': crossing}


def run(name: str, motions: Sequence[Motion], checkpoint: Optional[Path], args) -> Dict:
    """Entry point of ``hmp evaluate`` for the optimising experiments."""
    from ..model.history_start import start_named
    from ..model.predictor import MotionPredictor
    from ..optim.config import OptimizationConfig
    from .plots import plot_top_views

    if checkpoint is None:
        raise ValueError(f'the {name} experiment needs a network: pass --model CKPT')
    predictor = MotionPredictor.from_checkpoint(
        checkpoint, dtype=torch.float64, start=start_named(getattr(args, 'start', None) or 'history'))
    config = (OptimizationConfig.from_yaml(args.config) if getattr(args, 'config', None)
              else _default_config())
    predictor.use_delta_mode(config.delta_mode)
    started = time.perf_counter()
    report, details = EXPERIMENTS[name](predictor, motions, config,
                                        max_windows=getattr(args, 'max_windows', None))
    report['wall_time_s'] = time.perf_counter() - started
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot_top_views(name, details, out)
    return report


def _default_config():
    from ..optim.config import OptimizationConfig
    from ..resources import config_path

    try:
        return OptimizationConfig.from_yaml(config_path('optimization.yaml'))
    except FileNotFoundError:
        return OptimizationConfig.default()
