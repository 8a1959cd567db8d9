"""Replay evaluation: what a live predictor published, scored against the bag (ROS-free).

The bag player (``evaluate:=true``) feeds a :class:`LiveEvaluation` with

* every frame it publishes (:meth:`~LiveEvaluation.frame_published`: the
  stamp and the wall time it went out),
* every predicted trajectory it hears (:meth:`~LiveEvaluation.trajectory_received`):
  ``/human/predicted_trajectory`` (the published, possibly optimised
  prediction) and ``/human/network_trajectory`` (``network=True``: the plain
  network prediction, published only when the predictor optimised),
* every robot plan it hears (:meth:`~LiveEvaluation.plan_received`,
  ``/robot/planned_path``),

and at the end asks for :meth:`~LiveEvaluation.report`: the ``hmp evaluate
--experiment forecast`` schema (``horizons_ms``, ``n_windows``, ``files``,
``methods`` with body and wrist errors per horizon, see
:mod:`hmp_ros.evaluation.metrics`) plus a ``live`` section.

Methods. A stamp heard on both topics scores ``network`` from
``/human/network_trajectory`` and ``optimised`` from
``/human/predicted_trajectory``; a stamp heard only on
``/human/predicted_trajectory`` scores ``network``. The decision is taken
in :meth:`~LiveEvaluation.report`, after everything arrived. The baselines
``zero_velocity`` and ``constant_velocity`` are scored on the same windows
from the bag's own history (exp-maps of the whole recording, as
``hmp evaluate`` does).

Windows. A prediction's header stamp must be the stamp of a bag frame
(exactly); its history is the ``observed`` bag frames ending there and its
truth the bag frames at the stamp plus ``k / rate`` (k = 1 .. the longest
horizon). Bag frames and predicted points are matched to those times within
``tolerance_ns`` (0.5 ms: captures stamped at 0.0333333 s steps drift from
the exact 1/30 s grid by well under that). A prediction whose future runs
past the end of the bag is **skipped** (counted as ``beyond_end``), so every
method is scored on whole windows at every horizon, as offline. So is one
whose first point is more than a frame after its stamp (``continued``: a late
answer taken from a newer cycle's prediction, :mod:`hmp_ros.late_answers`).

Robot plans. Each ``nav_msgs/Path`` pose (the current pose at the header
stamp, then one per predicted step) is compared with the person's true key
points at the pose's stamp: the plan's clearance is the smallest planar
(x-y) distance over its poses and the 9 key points, minus ``robot_radius``.
A plan whose clearance is below ``safety_distance`` counts as a collision.
Poses past the end of the bag are left out; a plan with no pose inside the
bag is skipped.

Timing. The answered fraction is the number of distinct stamps heard on
``/human/predicted_trajectory`` over the frames published after the first
second of history (the ``observed - 1`` frames the network needs before its
first prediction). Latency is the wall time a message arrived minus the wall
time the frame with its header stamp was published (same clock).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from . import state as state_layout
from .dataset import content_of, is_test_file
from .evaluation import baselines
from .evaluation.forecast import HORIZONS_MS, Forecaster
from .evaluation.metrics import horizon_errors, horizon_frames, key_point_distances
from .kinematics import HumanModel
from .skeleton import STATE_DIM

NETWORK = 'network'
OPTIMISED = 'optimised'
NS_PER_S = 1_000_000_000
MATCH_TOLERANCE_NS = 500_000
DEFAULT_ROBOT_RADIUS = 0.3
DEFAULT_SAFETY_DISTANCE = 0.2
FRAME_ID = 'world'
BEYOND_END_POLICY = ('skipped: a prediction is scored only when the bag holds its whole future '
                     'up to the longest horizon')


@dataclass
class _Trajectory:
    stamp_ns: int
    times_ns: np.ndarray       # (T,) offsets from the stamp
    states: np.ndarray         # (T, 66) URDF
    wall_ns: int


@dataclass
class _Plan:
    stamp_ns: int
    pose_stamps_ns: np.ndarray  # (N,)
    positions: np.ndarray       # (N, 3)
    wall_ns: int


@dataclass
class _Window:
    stamp_ns: int
    end: int                    # bag index of the stamp
    history: np.ndarray         # (observed,) bag indices
    future: np.ndarray          # (longest,) bag indices at stamp + k / rate
    targets_ns: np.ndarray      # (longest,) stamp + k / rate


def latency_summary(latencies_ns: Sequence[int]) -> Dict[str, Any]:
    """``{'n', 'p50_ms', 'p95_ms', 'max_ms'}`` (None without samples)."""
    values = np.asarray(latencies_ns, dtype=np.float64) / 1e6
    if values.size == 0:
        return {'n': 0, 'p50_ms': None, 'p95_ms': None, 'max_ms': None}
    return {'n': int(values.size), 'p50_ms': float(np.percentile(values, 50)),
            'p95_ms': float(np.percentile(values, 95)), 'max_ms': float(values.max())}


def _match(stamps: np.ndarray, targets: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """Index of the stamp nearest each target, -1 where none is within the tolerance."""
    if stamps.size == 0:
        return np.full(targets.shape, -1, dtype=np.int64)
    right = np.clip(np.searchsorted(stamps, targets), 1, max(stamps.size - 1, 1))
    left = right - 1
    if stamps.size == 1:
        left = right = np.zeros_like(targets)
    pick = np.where(np.abs(stamps[left] - targets) <= np.abs(stamps[right] - targets),
                    left, right)
    return np.where(np.abs(stamps[pick] - targets) <= tolerance_ns, pick, -1).astype(np.int64)


def _split_of(name: str) -> Optional[str]:
    """'test' / 'train' for a dataset clip name, None for anything else."""
    if content_of(name) in ('unknown', 'synthetic'):
        return None
    return 'test' if is_test_file(name) else 'train'


class LiveEvaluation:
    """Scores predictions and robot plans received during a replay (see the module doc).

    ``stamps_ns`` (N,) and ``states_urdf`` (N, 66): the recording being
    played (its own future is the ground truth); ``human``: the subject's
    kinematics (default adult if None); ``name``: the recording's name (the
    report's ``files``); ``horizons_ms``, ``rate`` and ``observed``: as in
    ``hmp evaluate --experiment forecast`` (horizons at the model rate, the
    frames of history a prediction needs).
    """

    def __init__(self, stamps_ns: Sequence[int], states_urdf: np.ndarray,
                 human: Optional[HumanModel] = None, *, name: str = 'recording',
                 horizons_ms: Sequence[float] = HORIZONS_MS, rate: float = 30.0,
                 observed: int = 30, robot_radius: float = DEFAULT_ROBOT_RADIUS,
                 safety_distance: float = DEFAULT_SAFETY_DISTANCE, frame_id: str = FRAME_ID,
                 tolerance_ns: int = MATCH_TOLERANCE_NS):
        stamps = np.asarray(stamps_ns)
        if stamps.ndim != 1 or stamps.size == 0 or stamps.dtype.kind not in 'iu':
            raise ValueError(f'stamps_ns must be a non-empty 1-D integer array, got '
                             f'{stamps.dtype} {stamps.shape}')
        stamps = stamps.astype(np.int64)
        if np.any(np.diff(stamps) <= 0):
            raise ValueError('stamps_ns must be strictly increasing')
        states = np.asarray(states_urdf, dtype=np.float64)
        if states.shape != (stamps.size, STATE_DIM) or not np.isfinite(states).all():
            raise ValueError(f'states_urdf must be finite with shape ({stamps.size}, {STATE_DIM}), '
                             f'got {states.shape}')
        if not (isinstance(rate, (int, float)) and np.isfinite(rate) and rate > 0):
            raise ValueError(f'rate must be a positive number of Hz, got {rate!r}')
        if isinstance(observed, bool) or not isinstance(observed, (int, np.integer)) \
                or observed < 2:
            raise ValueError(f'observed must be an integer >= 2, got {observed!r}')
        for label, value in (('robot_radius', robot_radius),
                             ('safety_distance', safety_distance)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ValueError(f'{label} must be a non-negative number of metres, got {value!r}')
        self.stamps_ns = stamps
        self.states = states
        self.human = human or HumanModel.default()
        self.name = str(name)
        self.horizons_ms = [float(h) for h in horizons_ms]
        self.rate = float(rate)
        self.observed = int(observed)
        self.frames = horizon_frames(self.horizons_ms, self.rate)   # 1-based, at the model rate
        self.longest = int(self.frames.max())
        self.robot_radius = float(robot_radius)
        self.safety_distance = float(safety_distance)
        self.frame_id = str(frame_id)
        self.tolerance_ns = int(tolerance_ns)
        self._index = {int(s): i for i, s in enumerate(stamps.tolist())}
        self._truth_points = self.human.key_points(states)          # (N, 9, 3)
        self._expmap = state_layout.urdf_to_expmap(states, time_axis=0)
        self._published: Dict[int, int] = {}
        self._received: Dict[bool, Dict[int, _Trajectory]] = {False: {}, True: {}}
        self._plans: Dict[int, _Plan] = {}
        self._counts: Counter = Counter()

    @classmethod
    def from_recording(cls, recording, **kwargs) -> 'LiveEvaluation':
        """From a :class:`hmp_ros.bag_io.HumanRecording` (its URDF gives the kinematics)."""
        human = (HumanModel.from_urdf_string(recording.urdf) if recording.urdf
                 else HumanModel.default())
        path = Path(recording.path)
        kwargs.setdefault('name', path.stem if path.suffix else path.name)
        return cls(recording.stamps_ns, recording.states, human, **kwargs)

    # ----------------------------------------------------------------- input
    def frame_published(self, stamp_ns: int, wall_ns: int) -> None:
        """The player published the frame stamped ``stamp_ns`` at wall time ``wall_ns``."""
        self._published.setdefault(int(stamp_ns), int(wall_ns))

    def trajectory_received(self, stamp_ns: int, times_from_start_ns, states_urdf,
                            wall_ns: int, network: bool = False) -> bool:
        """A predicted trajectory arrived (``network``: on /human/network_trajectory).

        ``times_from_start_ns`` (T,) are the points' offsets from ``stamp_ns``,
        ``states_urdf`` (T, 66). The first one per stamp and topic is kept;
        returns False for a repeat (counted). Raises ``ValueError`` for
        malformed arrays.
        """
        times = np.asarray(times_from_start_ns)
        states = np.asarray(states_urdf, dtype=np.float64)
        if times.ndim != 1 or times.size == 0 or times.dtype.kind not in 'iu':
            raise ValueError(f'times_from_start_ns must be a non-empty 1-D integer array, '
                             f'got {times.dtype} {times.shape}')
        if states.shape != (times.size, STATE_DIM):
            raise ValueError(f'states must have shape ({times.size}, {STATE_DIM}), '
                             f'got {states.shape}')
        if not np.isfinite(states).all():
            raise ValueError('trajectory states must be finite')
        received = self._received[bool(network)]
        stamp = int(stamp_ns)
        if stamp in received:
            self._counts['duplicate_' + ('network' if network else 'predicted')] += 1
            return False
        received[stamp] = _Trajectory(stamp, times.astype(np.int64), states.copy(), int(wall_ns))
        return True

    def plan_received(self, frame_id: str, stamp_ns: int, pose_stamps_ns, positions,
                      wall_ns: int) -> bool:
        """A robot plan arrived: header ``frame_id`` and ``stamp_ns``, pose stamps (N,) and
        positions (N, 3) or (N, 2). False (counted) for another frame or a repeated stamp."""
        stamps = np.asarray(pose_stamps_ns)
        xyz = np.asarray(positions, dtype=np.float64)
        if stamps.ndim != 1 or stamps.size == 0 or stamps.dtype.kind not in 'iu':
            raise ValueError('pose_stamps_ns must be a non-empty 1-D integer array')
        if xyz.ndim != 2 or xyz.shape[0] != stamps.size or xyz.shape[1] not in (2, 3) \
                or not np.isfinite(xyz).all():
            raise ValueError(f'positions must be finite with shape ({stamps.size}, 3), '
                             f'got {xyz.shape}')
        if frame_id != self.frame_id:
            self._counts['plan_wrong_frame'] += 1
            return False
        stamp = int(stamp_ns)
        if stamp in self._plans:
            self._counts['duplicate_plan'] += 1
            return False
        self._plans[stamp] = _Plan(stamp, stamps.astype(np.int64), xyz[:, :2].copy(),
                                   int(wall_ns))
        return True

    # --------------------------------------------------------------- windows
    def _grid(self, stamp_ns: int, steps: np.ndarray) -> np.ndarray:
        return stamp_ns + np.round(steps * (NS_PER_S / self.rate)).astype(np.int64)

    def window(self, stamp_ns: int) -> Tuple[Optional[_Window], str]:
        """The bag window ending at ``stamp_ns``, or None and why it cannot be scored."""
        stamp = int(stamp_ns)
        end = self._index.get(stamp)
        if end is None:
            return None, 'unknown_stamp'
        history = _match(self.stamps_ns, self._grid(stamp, np.arange(1 - self.observed, 1)),
                         self.tolerance_ns)
        if (history < 0).any():
            return None, 'short_history'
        targets = self._grid(stamp, np.arange(1, self.longest + 1))
        future = _match(self.stamps_ns, targets, self.tolerance_ns)
        if (future < 0).any():
            beyond = targets[future < 0].max() > self.stamps_ns[-1] + self.tolerance_ns
            return None, 'beyond_end' if beyond else 'off_grid'
        return _Window(stamp, end, history, future, targets), ''

    def _predicted_rows(self, trajectory: _Trajectory, window: _Window) -> Optional[np.ndarray]:
        """Rows of the trajectory at the horizon frames, None if any is missing."""
        targets = window.targets_ns[self.frames - 1]
        rows = _match(trajectory.stamp_ns + trajectory.times_ns, targets, self.tolerance_ns)
        return None if (rows < 0).any() else rows

    def truth_points(self, windows: Sequence[_Window]) -> np.ndarray:
        """(W, H, 9, 3) true key points at the horizon frames."""
        return np.stack([self._truth_points[w.future[self.frames - 1]] for w in windows])

    def offline(self, windows: Sequence[_Window], methods: Mapping[str, Forecaster]
                ) -> Dict[str, Dict[str, list]]:
        """Errors of exp-map ``methods`` (``hmp evaluate`` forecasters) on ``windows``,
        from the bag's history (exp-maps of the whole recording, as offline)."""
        if not windows:
            return {}
        past = np.stack([self._expmap[w.history] for w in windows])
        truth = self.truth_points(windows)
        out = {}
        for name, forecast in methods.items():
            prediction = np.asarray(forecast(past, self.longest), dtype=np.float64)
            if prediction.shape != (len(windows), self.longest, STATE_DIM):
                raise ValueError(f'method {name} returned {prediction.shape}')
            with torch.no_grad():
                points = self.human.torch_key_points(
                    torch.from_numpy(prediction[:, self.frames - 1]), 'expmap').numpy()
            out[name] = self._errors(points, truth)
        return out

    def _errors(self, points: np.ndarray, truth: np.ndarray) -> Dict[str, list]:
        distances = key_point_distances(points, truth)                   # (W, H, 9)
        return horizon_errors(distances, np.arange(1, len(self.frames) + 1))

    def scored(self) -> Tuple[List[_Window], Dict[str, List[_Trajectory]], Counter]:
        """The scorable windows (sorted by stamp), the trajectory scored per method
        (``network``: one per window; ``optimised``: a subset) and the skip counts."""
        skipped: Counter = Counter()
        windows: List[_Window] = []
        chosen: Dict[str, List[Tuple[_Window, _Trajectory, np.ndarray]]] = {
            NETWORK: [], OPTIMISED: []}
        plain, published = self._received[True], self._received[False]
        for stamp in sorted(set(plain) | set(published)):
            window, why = self.window(stamp)
            if window is None:
                skipped[why] += 1
                continue
            network = plain.get(stamp, published.get(stamp))
            if network.times_ns[0] > NS_PER_S / self.rate + self.tolerance_ns:
                # A late answer continued from a newer cycle (hmp_ros.late_answers):
                # made after the frames it leaves out were observed, not a forecast
                # from this window's history.
                skipped['continued'] += 1
                continue
            rows = self._predicted_rows(network, window)
            if rows is None:
                skipped['short_prediction'] += 1
                continue
            windows.append(window)
            chosen[NETWORK].append((window, network, rows))
            if stamp in plain and stamp in published:
                opt_rows = self._predicted_rows(published[stamp], window)
                if opt_rows is None:
                    skipped['short_optimised_prediction'] += 1
                else:
                    chosen[OPTIMISED].append((window, published[stamp], opt_rows))
        return windows, chosen, skipped

    # --------------------------------------------------------------- results
    def _method_errors(self, picks) -> Dict[str, list]:
        points = np.stack([self.human.key_points(traj.states[rows]) for _, traj, rows in picks])
        return self._errors(points, self.truth_points([w for w, _, _ in picks]))

    def plan_clearances(self) -> Tuple[List[int], List[float], Counter]:
        """Stamps and clearances (m) of the scorable plans, and the skip counts."""
        stamps, clearances, skipped = [], [], Counter()
        for stamp in sorted(self._plans):
            plan = self._plans[stamp]
            rows = _match(self.stamps_ns, plan.pose_stamps_ns, self.tolerance_ns)
            inside = rows >= 0
            if not inside.any():
                skipped['beyond_end'] += 1
                continue
            people = self._truth_points[rows[inside], :, :2]              # (n, 9, 2)
            robot = plan.positions[inside][:, None, :]                    # (n, 1, 2)
            distance = float(np.linalg.norm(people - robot, axis=-1).min())
            stamps.append(stamp)
            clearances.append(distance - self.robot_radius)
        return stamps, clearances, skipped

    def _latencies(self, messages) -> List[int]:
        return [m.wall_ns - self._published[m.stamp_ns] for m in messages
                if m.stamp_ns in self._published]

    def _rate_hz(self, count: int) -> Optional[float]:
        walls = sorted(self._published.values())
        if len(walls) < 2 or walls[-1] <= walls[0]:
            return None
        return count / ((walls[-1] - walls[0]) / NS_PER_S)

    def timing(self) -> Dict[str, Any]:
        published = np.array(sorted(self._published), dtype=np.int64)
        if published.size:
            first_ready = self._grid(int(published[0]), np.array([self.observed - 1]))[0]
            eligible = set(published[published >= first_ready - self.tolerance_ns].tolist())
        else:
            eligible = set()
        predicted = self._received[False]
        answered = len(eligible & set(predicted))
        return {
            'frames_published': int(published.size),
            'frames_after_first_second': len(eligible),
            'answered_frames': answered,
            'answered_fraction': answered / len(eligible) if eligible else None,
            'trajectories': len(predicted),
            'network_trajectories': len(self._received[True]),
            'plans': len(self._plans),
            'trajectory_rate_hz': self._rate_hz(len(predicted)),
            'plan_rate_hz': self._rate_hz(len(self._plans)),
            'latency': {
                'trajectory': latency_summary(self._latencies(predicted.values())),
                'network_trajectory': latency_summary(
                    self._latencies(self._received[True].values())),
                'plan': latency_summary(self._latencies(self._plans.values())),
            },
        }

    def robot_plan_summary(self) -> Dict[str, Any]:
        stamps, clearances, skipped = self.plan_clearances()
        values = np.asarray(clearances)
        return {
            'received': len(self._plans),
            'scored': len(clearances),
            'collisions': int((values < self.safety_distance).sum()),
            'min_distance': float(values.min()) if values.size else None,
            'mean_min_distance': float(values.mean()) if values.size else None,
            'robot_radius': self.robot_radius,
            'safety_distance': self.safety_distance,
            'skipped': dict(skipped),
            'rejected_wrong_frame': int(self._counts['plan_wrong_frame']),
        }

    def report(self) -> Dict[str, Any]:
        """The ``hmp evaluate`` report of everything received so far, plus ``live``."""
        windows, chosen, skipped = self.scored()
        methods: Dict[str, Dict[str, list]] = {}
        if windows:
            methods.update(self.offline(windows, {
                'zero_velocity': baselines.zero_velocity,
                'constant_velocity': baselines.constant_velocity}))
            methods[NETWORK] = self._method_errors(chosen[NETWORK])
            if chosen[OPTIMISED]:
                methods[OPTIMISED] = self._method_errors(chosen[OPTIMISED])
        live = {
            'windows': {NETWORK: len(chosen[NETWORK]), OPTIMISED: len(chosen[OPTIMISED])},
            'skipped': dict(skipped),
            'beyond_end': BEYOND_END_POLICY,
            'duplicates': {k[len('duplicate_'):]: int(v) for k, v in self._counts.items()
                           if k.startswith('duplicate_')},
            'window_stamps_ns': [w.stamp_ns for w in windows],
            'optimised_stamps_ns': [w.stamp_ns for w, _, _ in chosen[OPTIMISED]],
            **self.timing(),
            'robot_plan': self.robot_plan_summary(),
        }
        return {'experiment': 'forecast', 'horizons_ms': list(self.horizons_ms),
                'n_windows': len(windows), 'files': [self.name], 'methods': methods,
                'split': _split_of(self.name), 'model': None, 'live': live}


# ---------------------------------------------------------------- offline check
def offline_network_forecast(evaluation: LiveEvaluation, checkpoint: Union[str, Path],
                             end_stamps_ns: Sequence[int], device: str = 'cpu'
                             ) -> Dict[str, Any]:
    """``hmp evaluate``-style network forecast on the windows ending at ``end_stamps_ns``.

    The same checkpoint on the bag's own history (its 30 frames ending at
    each stamp, exp-maps of the whole recording), scored against the same
    truth and horizons as the live report; a report with one method,
    ``network``. The live ``network`` errors should agree with it.
    """
    from .evaluation.methods import network_forecaster

    windows = []
    for stamp in end_stamps_ns:
        window, why = evaluation.window(int(stamp))
        if window is None:
            raise ValueError(f'no scorable window ends at {stamp} ns ({why})')
        windows.append(window)
    methods = evaluation.offline(windows, {NETWORK: network_forecaster(Path(checkpoint),
                                                                       device=device)})
    return {'experiment': 'forecast', 'horizons_ms': list(evaluation.horizons_ms),
            'n_windows': len(windows), 'files': [evaluation.name], 'methods': methods,
            'model': str(checkpoint)}


def format_live(report: Mapping[str, Any]) -> str:
    """A few lines summarising the ``live`` section of a report."""
    live = report['live']

    def ms(summary):
        if not summary['n']:
            return 'none received'
        return (f"p50 {summary['p50_ms']:.1f} ms, p95 {summary['p95_ms']:.1f} ms, "
                f"max {summary['max_ms']:.1f} ms ({summary['n']})")

    fraction = live['answered_fraction']
    skipped = ', '.join(f'{k} {v}' for k, v in sorted(live['skipped'].items()))
    lines = [
        f"answered {live['answered_frames']} of {live['frames_after_first_second']} frames "
        f"after the first second"
        + (f' ({100 * fraction:.1f} %)' if fraction is not None else ''),
        f"scored windows: network {live['windows'][NETWORK]}, optimised "
        f"{live['windows'][OPTIMISED]}" + (f' (skipped: {skipped})' if skipped else ''),
        f"latency, trajectory: {ms(live['latency']['trajectory'])}",
        f"latency, plan: {ms(live['latency']['plan'])}",
    ]
    plan = live['robot_plan']
    if plan['scored']:
        lines.append(f"robot plans: {plan['scored']} scored, {plan['collisions']} below the "
                     f"{plan['safety_distance']:g} m safety distance, min distance "
                     f"{plan['min_distance']:.3f} m (robot radius {plan['robot_radius']:g} m)")
    else:
        lines.append(f"robot plans: {plan['received']} received, none scored")
    return '\n'.join(lines)
