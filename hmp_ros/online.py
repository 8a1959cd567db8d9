"""Online prediction: a stream of observed states in, a predicted future out.

:class:`OnlinePredictor` is the core of the ``hmp_predictor`` node and never
imports rclpy. Per tracked person (a string id, ``'default'`` unless given)
it keeps a ring buffer of the latest observed URDF states with their stamps
(integer nanoseconds). Each :meth:`OnlinePredictor.step` then

1. reads the history the network needs: ``observed`` frames at the model
   rate (30 at 30 Hz), the last one at the newest stamp. When the input
   runs at another rate (or jitters) the frames are interpolated -- base
   translation linearly, every rotation by slerp; a sample within 0.5 ms of
   a grid time is taken as it is;
2. predicts ``horizon`` frames with the network (``stamps_ns`` are the newest
   stamp plus ``k / rate``, k = 1 .. horizon);
3. optionally bends the prediction (the seed's delta optimisation,
   :mod:`hmp_ros.optim`) toward a goal of one key point at the last step
   and/or away from the obstacles of a :class:`~hmp_ros.scene.primitives.Scene`.
   The solve is warm-started from the previous cycle's delta: with
   ``solver.warm_start_alignment: lag`` (the default) its step t is the old
   step with as many steps to the horizon's end; with ``time`` it is the old
   step t + shift, shift being the model frames the history advanced since
   (one when cycles run at the model rate). This runs under the iteration
   and wall-time budgets of the
   :class:`~hmp_ros.optim.config.OptimizationConfig`. When the solver's guard
   falls back, the unoptimised prediction is kept and reported
   (``fell_back``), and the warm start is dropped.

Input handling: a state whose stamp equals the newest one is dropped as a
duplicate, a slightly older one as out of order (both counted, see
:meth:`stats`); a gap longer than ``max_gap`` seconds, forwards or backwards
(a recording played again, a tracker restarted with another clock), starts
the history afresh (counted as a reset), since interpolating across it would
invent motion. A state that implies a speed beyond :mod:`hmp_ros.limits`
(``MAX_BASE_SPEED``, ``MAX_JOINT_SPEED``, plus the noise allowances) relative
to the newest buffered one is dropped (counted as ``too_fast``;
:meth:`OnlinePredictor.last_drop` says why). Malformed states (wrong size,
non-finite values or values beyond the limits of :mod:`hmp_ros.limits`, a
stamp that is not integer nanoseconds of a ROS time) raise ``ValueError``.

One bad frame must not cost the history, and a real jump must not be
refused forever; both are settled by :data:`CONFIRM_FRAMES` consistent
frames (in order, within ``max_gap`` and the speed limits of each other).
A history of fewer is young:

- after a reset by a gap, the previous history is set aside (with those of
  further resets, :data:`MAX_SET_ASIDE`, the shortest given up first) while
  the new one is young. A state that does not continue the new history but
  continues one set aside (a single frame stamped far in the past or
  future, then the stream goes on) brings that one back, the new one set
  aside in its place (counted as ``resets_undone``); one as old as a
  history set aside is a duplicate or out of order as it would be there;
- too-fast states are kept in a few short chains of states consistent with
  each other (:data:`MAX_CHAINS`, the least recently extended one given up
  first); a chain of ``CONFIRM_FRAMES`` starts the history afresh from it
  (counted as a reset): a tracker that re-identified someone, or the newest
  buffered state was the absurd one (the first state after a reset has
  nothing to be checked against);
- a state that continues a young history and also a longer history set
  aside, or a chain at least as long (newer, so the closer check), joins
  that one instead: far enough in time from a lone absurd state, a real one
  passes the speed check again (a joint flipped by pi is caught only
  within 60 ms at 50 rad/s).

An accepted state drops the chains, so isolated too-fast states never
start a history. A valid stream meets none of these cases: its history is
what it was without them.

Threads: input (:meth:`add`, the setters) and :meth:`step` may run in
different threads (a node's subscriptions and its compute timer); the
buffers are guarded by a lock and a step works on a snapshot of the history.
The network's rollout is encoded once per step
(:meth:`~hmp_ros.model.predictor.MotionPredictor.prepare`) and the solver's
Jacobian rows come from batched passes of it.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from . import late_answers as late_answer_modes
from . import limits
from . import rotations
from . import state as state_layout
from .goal_error import end_of_horizon_goal_error
from .kinematics import HumanModel
from .model.predictor import MotionPredictor, PreparedRollout
from .optim.config import OptimizationConfig
from .optim.problem import HumanTask, MotionProblem, observed_base_travel
from .optim.solver import SolveResult, WarmStart
from .scene.primitives import Scene
from .skeleton import KEY_POINT_INDEX, KEY_POINTS, NUM_ROTATIONS, STATE_DIM, STATE_NAMES

DEFAULT_PERSON = 'default'
DEFAULT_HORIZON = 30
MAX_HORIZON = 120
NS_PER_S = 1_000_000_000
# A buffered sample this close to a grid time is used as it is (no interpolation).
SNAP_NS = 500_000
# Frames a late cycle may still answer (the history buffer keeps them).
CATCH_UP_FRAMES = 15
# Hard cap of buffered samples per person (a 1 kHz source fills it in 4 s).
MAX_BUFFERED = 4096
# Consistent frames that settle a jump (see the module doc): 0.1 s at 30 Hz,
# more than a glitch repeats, few enough that a real jump costs little.
CONFIRM_FRAMES = 3
# Chains of too-fast states followed at once: the real stream and a few
# interleaved bad ones.
MAX_CHAINS = 4
# Histories set aside by resets not yet confirmed: the real one and a few
# jumps of a glitching clock.
MAX_SET_ASIDE = 3
# Stamps must be a ROS time (builtin_interfaces/Time: int32 seconds).
MIN_STAMP_NS = -(2**31) * NS_PER_S
MAX_STAMP_NS = 2**31 * NS_PER_S - 1
# SolveResult.status of a cold start left to the preparation phase (solver.cold_start).
DEFERRED = 'deferred'
# What a cold goal-only solve costs in linearisations: one, plus a batched trial
# rollout of about 0.35 of one (measured: 8 against 23 ms on the bench's CPU).
COLD_SOLVE_LINEARISATIONS = 1.4
# s: what a linearisation is assumed to take until a preparation phase has measured one
# (23-28 ms for the shipped model on the bench's CPU).
LINEARISATION_ESTIMATE_S = 0.03


class NotReadyError(RuntimeError):
    """Not enough history buffered for a prediction (see :meth:`OnlinePredictor.ready`)."""


@dataclass
class Prediction:
    """One cycle's predicted future of one person.

    ``stamps_ns[k]`` is the time of frame k: the newest observed stamp plus
    ``(k + 1) / rate``. ``states_urdf`` are URDF joint values (JointState
    layout), ``key_points`` the :data:`~hmp_ros.skeleton.KEY_POINTS` in
    metres (world frame). ``optimised`` is True when the returned frames are
    the solver's; ``fell_back`` when a solve was attempted and its guard
    returned the unoptimised prediction instead. Times are seconds.
    """

    person: str
    stamps_ns: np.ndarray          # (T,) int64
    states_urdf: np.ndarray        # (T, 66)
    key_points: np.ndarray         # (T, 9, 3)
    optimised: bool
    fell_back: bool
    solve_time: float
    predict_time: float
    last_stamp_ns: int             # newest observed state
    rate: float                    # Hz of the frames
    age: float = 0.0               # s from the newest observed state to ``now_ns``
    warm_started: bool = False
    warm_shift: int = 0            # frames the history advanced since the warm start's cycle
    solver: Optional[Dict[str, Any]] = None   # SolveResult.summary() when a solve ran
    reason: str = ''               # why it is not optimised (or why the solve fell back)
    network_states_urdf: Optional[np.ndarray] = None   # (T, 66): the network's own prediction
    goal_error: Optional[float] = None   # m, goal key point at the last step to the goal
    # A late frame's answer continued from a newer cycle's prediction (hmp_ros.late_answers):
    # that cycle's newest stamp; its frames then start after the observed ones. None: a
    # prediction from this frame's own history.
    continued_from_ns: Optional[int] = None
    # A late frame's answer bent by the newest solve's delta, carried on (not solved for
    # this window): not ``optimised``, yet not the network's either, which is then in
    # ``network_states_urdf``.
    delta_carried: bool = False

    @property
    def horizon(self) -> int:
        return int(self.stamps_ns.shape[0])

    @property
    def time_from_start_ns(self) -> np.ndarray:
        """(T,) ns from the newest observed state to each frame."""
        return self.stamps_ns - self.last_stamp_ns


def _buffer() -> Deque:
    return deque(maxlen=MAX_BUFFERED)


@dataclass
class _History:
    """A history set aside by a reset, until the new history is confirmed."""

    stamps: Deque[int]
    states: Deque[np.ndarray]
    warm: WarmStart
    warm_stamp: Optional[int]


@dataclass
class _Track:
    """History and optimisation state of one person."""

    stamps: Deque[int] = field(default_factory=_buffer)
    states: Deque[np.ndarray] = field(default_factory=_buffer)
    received: int = 0
    accepted: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    resets: int = 0
    too_fast: int = 0
    resets_undone: int = 0
    warm: WarmStart = field(default_factory=WarmStart)
    warm_stamp: Optional[int] = None   # newest stamp of the cycle the warm start came from
    goal: Optional[np.ndarray] = None
    goal_index: int = KEY_POINT_INDEX['rWrist']
    # (warm_stamp, problem) of the newest solve, for prepare(): valid while
    # warm_stamp is the track's (its solution is the warm start's).
    prepared: Optional[Tuple[int, Any]] = None
    # warm_stamp of a deferred cold start (solver.cold_start): its preparation
    # phase takes the solve's first step as well as linearising.
    deferred_stamp: Optional[int] = None
    # (66,) share of each state channel the newest solve took from its rollout with
    # delta (HumanTask.state_mask; None: all): late answers carrying that delta
    # blend alike, so they are the same prediction as the cycle's.
    state_mask: Optional[torch.Tensor] = None
    state_hold: Optional[torch.Tensor] = None     # HumanTask.state_hold, blended likewise
    # Histories replaced by resets since the current one was confirmed.
    set_aside: List[_History] = field(default_factory=list)
    # Chains of too-fast (stamp, state), each consistent in itself; the
    # most recently extended chain last.
    chains: List[List[Tuple[int, np.ndarray]]] = field(default_factory=list)
    last_drop: str = ''

    def counters(self) -> Dict[str, int]:
        return {'received': self.received, 'accepted': self.accepted,
                'duplicates': self.duplicates, 'out_of_order': self.out_of_order,
                'resets': self.resets, 'too_fast': self.too_fast,
                'resets_undone': self.resets_undone, 'buffered': len(self.stamps)}


def _prepares_deferred(track: _Track) -> bool:
    """Whether the track's pending preparation is that of a deferred cold start."""
    return track.prepared is not None and track.deferred_stamp is not None \
        and track.prepared[0] == track.deferred_stamp


def _check_horizon(horizon) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise ValueError(f'horizon must be an integer number of frames, got {horizon!r}')
    if not 1 <= int(horizon) <= MAX_HORIZON:
        raise ValueError(f'horizon must be in 1..{MAX_HORIZON} frames, got {horizon}')
    return int(horizon)


def _key_index(name: str) -> int:
    if name not in KEY_POINT_INDEX:
        raise ValueError(f'unknown key point {name!r}; one of {", ".join(KEY_POINTS)}')
    return KEY_POINT_INDEX[name]


def _slerp_rotations(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Euler XYZ rotations (N, R, 3) a -> b at fractions w (N,): shortest-arc slerp."""
    qa = rotations.matrix_to_quat(rotations.euler_xyz_to_matrix(a))
    qb = rotations.matrix_to_quat(rotations.euler_xyz_to_matrix(b))
    dot = (qa * qb).sum(-1, keepdims=True)
    qb = np.where(dot < 0, -qb, qb)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    ww = w[:, None, None]
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    ca = np.where(small, 1 - ww, np.sin((1 - ww) * theta) / safe)
    cb = np.where(small, ww, np.sin(ww * theta) / safe)
    q = ca * qa + cb * qb
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return rotations.matrix_to_euler_xyz(rotations.quat_to_matrix(q))


def resample_states(stamps_ns: np.ndarray, states: np.ndarray, grid_ns: np.ndarray) -> np.ndarray:
    """URDF states (N, 66) at increasing ``stamps_ns`` -> states at ``grid_ns`` (M, 66).

    Grid times within :data:`SNAP_NS` of a sample take that sample; others
    are interpolated between their neighbours (base translation linearly,
    rotations by slerp). Grid times outside the samples are clamped to the
    first/last sample.
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    states = np.asarray(states, dtype=np.float64)
    grid_ns = np.asarray(grid_ns, dtype=np.int64)
    if states.ndim != 2 or states.shape != (stamps_ns.shape[0], STATE_DIM) or len(states) == 0:
        raise ValueError(f'states must be (N >= 1, {STATE_DIM}) matching the stamps')
    if len(stamps_ns) == 1:
        return np.repeat(states, len(grid_ns), axis=0)
    i1 = np.clip(np.searchsorted(stamps_ns, grid_ns, side='left'), 1, len(stamps_ns) - 1)
    i0 = i1 - 1
    t0, t1 = stamps_ns[i0], stamps_ns[i1]
    w = np.clip((grid_ns - t0) / (t1 - t0).astype(np.float64), 0.0, 1.0)
    w = np.where(np.abs(grid_ns - t0) <= SNAP_NS, 0.0, w)
    w = np.where(np.abs(t1 - grid_ns) <= SNAP_NS, 1.0, w)
    out = np.where((w >= 1.0)[:, None], states[i1], states[i0])
    mid = (w > 0.0) & (w < 1.0)
    if mid.any():
        a, b, wm = states[i0[mid]], states[i1[mid]], w[mid]
        base = a[:, :3] + wm[:, None] * (b[:, :3] - a[:, :3])
        rot = _slerp_rotations(a[:, 3:].reshape(-1, NUM_ROTATIONS, 3),
                               b[:, 3:].reshape(-1, NUM_ROTATIONS, 3), wm)
        out[mid] = np.concatenate((base, rot.reshape(-1, NUM_ROTATIONS * 3)), axis=1)
    return out


def spaced_stamps(stamps: Sequence[int], after_ns: Optional[int], newest_ns: Optional[int],
                  spacing_ns: int) -> List[int]:
    """Of ``stamps`` (increasing), those at least ``spacing_ns`` (less a 10 %
    slack for jitter) after the previous one kept, the first one counted from
    ``after_ns``, and as far before ``newest_ns``, which is answered anyway."""
    gap = int(0.9 * spacing_ns)
    kept: List[int] = []
    last = after_ns
    for stamp in stamps:
        if last is not None and stamp - last < gap:
            continue
        if newest_ns is not None and newest_ns - stamp < gap:
            break
        kept.append(int(stamp))
        last = stamp
    return kept


class OnlinePredictor:
    """Buffers observed states per person and predicts (and bends) their future.

    ``predictor``: the network; ``human``: the subject's kinematics (default
    adult if None); ``horizon``: predicted frames (1..120, at the model
    rate); ``config``: optimisation settings (``OptimizationConfig.default()``
    if None); ``optimise``: bend predictions when a goal or obstacles are
    set; ``goal_key_point``: the key point a goal is for; ``max_gap``:
    seconds between two states beyond which the history restarts;
    ``max_base_speed`` (m/s) and ``max_joint_speed`` (rad/s): speeds beyond
    which a state is dropped as too fast (defaults: :mod:`hmp_ros.limits`);
    ``late_answer_mode``: how :meth:`step_with_late` answers the frames a cycle
    missed, ``'continued'`` or ``'own_history'`` (:mod:`hmp_ros.late_answers`).
    """

    def __init__(self, predictor: MotionPredictor, human: Optional[HumanModel] = None,
                 horizon: int = DEFAULT_HORIZON, config: Optional[OptimizationConfig] = None,
                 optimise: bool = False, goal_key_point: str = 'rWrist', max_gap: float = 0.5,
                 max_base_speed: float = limits.MAX_BASE_SPEED,
                 max_joint_speed: float = limits.MAX_JOINT_SPEED,
                 late_answer_mode: str = 'continued'):
        if not isinstance(predictor, MotionPredictor):
            raise TypeError(f'predictor must be a MotionPredictor, got {type(predictor).__name__}')
        self.predictor = predictor
        self.human = human or HumanModel.default()
        self.horizon = _check_horizon(horizon)
        self.config = config if config is not None else OptimizationConfig.default()
        if not isinstance(self.config, OptimizationConfig):
            raise TypeError('config must be an OptimizationConfig')
        predictor.use_delta_mode(self.config.delta_mode)
        self.optimise = bool(optimise)
        self.goal_index = _key_index(goal_key_point)
        if not (isinstance(max_gap, (int, float)) and math.isfinite(max_gap) and max_gap > 0):
            raise ValueError(f'max_gap must be a positive number of seconds, got {max_gap!r}')
        self.max_gap_ns = int(round(max_gap * NS_PER_S))
        if self.max_gap_ns <= self.frame_ns:
            raise ValueError(f'max_gap ({max_gap} s) must exceed one model frame '
                             f'({1 / self.rate:.4f} s)')
        for name, value in (('max_base_speed', max_base_speed),
                            ('max_joint_speed', max_joint_speed)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        self.max_base_speed = float(max_base_speed)
        self.max_joint_speed = float(max_joint_speed)
        self.late_answer_mode = late_answer_modes.check_mode(late_answer_mode)
        self.scene: Optional[Scene] = None
        self._tracks: Dict[str, _Track] = {}
        self._lock = threading.RLock()
        # s of the newest preparation phase (one exact linearisation), for cold_start 'auto'.
        self.linearisation_time: Optional[float] = None

    @classmethod
    def from_checkpoint(cls, path: Union[str, Path], device: str = 'cpu', **kwargs
                        ) -> 'OnlinePredictor':
        return cls(MotionPredictor.from_checkpoint(path, device=device), **kwargs)

    # ------------------------------------------------------------ properties
    @property
    def rate(self) -> float:
        return float(self.predictor.rate)

    @property
    def observed(self) -> int:
        return int(self.predictor.observed)

    @property
    def frame_ns(self) -> float:
        return NS_PER_S / self.rate

    @property
    def window_ns(self) -> int:
        """Time spanned by the history the network reads (observed - 1 frames)."""
        return int(round((self.observed - 1) * self.frame_ns))

    def people(self) -> List[str]:
        return list(self._tracks)

    # ------------------------------------------------------------- settings
    def set_horizon(self, horizon: int) -> None:
        self.horizon = _check_horizon(horizon)

    def set_human(self, human: HumanModel) -> None:
        """A new subject (e.g. from a robot_description): warm starts are dropped."""
        if not isinstance(human, HumanModel):
            raise TypeError(f'human must be a HumanModel, got {type(human).__name__}')
        with self._lock:
            self.human = human
            for track in self._tracks.values():
                track.warm.reset()
                track.warm_stamp = None

    def set_scene(self, scene: Optional[Scene]) -> None:
        if scene is not None and not isinstance(scene, Scene):
            raise TypeError(f'scene must be a Scene or None, got {type(scene).__name__}')
        self.scene = scene if scene else None

    def set_goal(self, point, key_point: Optional[str] = None,
                 person: str = DEFAULT_PERSON) -> None:
        """Goal (x, y, z in metres, world frame) of ``key_point`` at the last
        predicted step; ``None`` clears it."""
        index = None if key_point is None else _key_index(key_point)
        goal = None
        if point is not None:
            goal = np.asarray(point, dtype=np.float64).reshape(-1)
            if goal.size != 3 or not np.all(np.isfinite(goal)):
                raise ValueError(f'goal must be 3 finite numbers (x, y, z), got {point!r}')
        with self._lock:
            track = self._track(person)
            if index is not None:
                track.goal_index = index
            track.goal = goal

    def goal_key_index(self, person: str = DEFAULT_PERSON) -> int:
        """Index (in KEY_POINTS) of the key point the goal of ``person`` is for."""
        track = self._tracks.get(person)
        return self.goal_index if track is None else track.goal_index

    def goal(self, person: str = DEFAULT_PERSON) -> Optional[np.ndarray]:
        track = self._tracks.get(person)
        return None if track is None or track.goal is None else track.goal.copy()

    def reset(self, person: Optional[str] = None) -> None:
        """Forget the history of ``person`` (all people if None)."""
        with self._lock:
            if person is None:
                self._tracks.clear()
            else:
                self._tracks.pop(person, None)

    def _track(self, person: str) -> _Track:
        if not isinstance(person, str) or not person:
            raise ValueError(f'person id must be a non-empty string, got {person!r}')
        if person not in self._tracks:
            self._tracks[person] = _Track(warm=WarmStart(self.config.warm_start_shift),
                                          goal_index=self.goal_index)
        return self._tracks[person]

    # ----------------------------------------------------------------- input
    def add(self, stamp_ns: int, state_urdf, person: str = DEFAULT_PERSON) -> bool:
        """Buffer one observed URDF state; False if dropped (duplicate, out of
        order or too fast: :meth:`last_drop` says why).

        Raises ``ValueError`` for a malformed state or stamp (nothing is buffered).
        """
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)):
            raise ValueError(f'stamp must be integer nanoseconds, got {stamp_ns!r}')
        stamp = int(stamp_ns)
        if not MIN_STAMP_NS <= stamp <= MAX_STAMP_NS:
            raise ValueError(f'stamp {stamp} ns is not a ROS time (int32 seconds)')
        state = np.asarray(state_urdf, dtype=np.float64)
        if state.shape != (STATE_DIM,):
            raise ValueError(f'state must have {STATE_DIM} values, got shape {state.shape}')
        if not np.all(np.isfinite(state)):
            raise ValueError('state contains non-finite values')
        beyond = limits.out_of_bounds(state)
        if beyond.size:
            raise ValueError('state is beyond the physical limits of hmp_ros.limits at '
                             + ', '.join(f'{STATE_NAMES[i]} = {state[i]:.3g}' for i in beyond[:8]))
        with self._lock:
            return self._add(stamp, state, person)

    def last_drop(self, person: str = DEFAULT_PERSON) -> str:
        """Why the newest dropped state of ``person`` was dropped ('' if none was)."""
        track = self._tracks.get(person)
        return '' if track is None else track.last_drop

    def _too_fast(self, stamp0: int, state0: np.ndarray, stamp: int, state: np.ndarray
                  ) -> Optional[str]:
        return limits.implausible_motion(stamp - stamp0, state0, state,
                                         self.max_base_speed, self.max_joint_speed)

    def _continues(self, stamp0: int, state0: np.ndarray, stamp: int, state: np.ndarray) -> bool:
        """``stamp, state`` can follow ``stamp0, state0`` in one stream."""
        return (0 < stamp - stamp0 <= self.max_gap_ns
                and limits.within_speed_limits(stamp - stamp0, state0, state,
                                               self.max_base_speed, self.max_joint_speed))

    def _add(self, stamp: int, state: np.ndarray, person: str) -> bool:
        track = self._track(person)
        track.received += 1
        if track.stamps and self._continues(track.stamps[-1], track.states[-1], stamp, state):
            if len(track.stamps) < CONFIRM_FRAMES and self._outvoted(track, stamp, state):
                return True
            self._append(track, stamp, state)
            return True
        # Not the current history's next state: maybe one set aside by a reset goes on.
        for i in range(len(track.set_aside) - 1, -1, -1):   # the newest first
            old = track.set_aside[i]
            if self._continues(old.stamps[-1], old.states[-1], stamp, state):
                self._undo_reset(track, i)
                self._append(track, stamp, state)
                return True
        # Stale against the current history or one set aside: a duplicate or late.
        for history in [track.stamps] + [old.stamps for old in track.set_aside]:
            if not history:
                continue
            newest = history[-1]
            if stamp == newest:
                track.duplicates += 1
                track.last_drop = f'duplicate stamp {stamp} ns'
                return False
            if newest - self.max_gap_ns <= stamp < newest:
                track.out_of_order += 1
                track.last_drop = (f'stamp {stamp} ns is {(newest - stamp) / 1e6:.3f} ms older '
                                   'than the newest state')
                return False
        if track.stamps:
            newest = track.stamps[-1]
            if 0 < stamp - newest <= self.max_gap_ns:   # in time, but too fast
                why = self._too_fast(newest, track.states[-1], stamp, state)
                return self._drop_too_fast(track, stamp, state, why)
            # A gap: afresh, from the dropped states this one goes on from, if any
            # (the newest state was the absurd one, and the stream is older than it).
            chain = self._chain_continued_by(track, stamp, state)
            self._commit(track, (chain or []) + [(stamp, state)])
            return True
        self._append(track, stamp, state)
        return True

    def _chain_continued_by(self, track: _Track, stamp: int, state: np.ndarray, longest: int = 0):
        """The newest chain of at least ``longest`` dropped states that this one
        continues (removed from the chains), or None."""
        for i in range(len(track.chains) - 1, -1, -1):
            chain = track.chains[i]
            if len(chain) >= longest and self._continues(*chain[-1], stamp, state):
                return track.chains.pop(i)
        return None

    def _outvoted(self, track: _Track, stamp: int, state: np.ndarray) -> bool:
        """A state that continues a young history and also a longer history
        set aside, or a chain of dropped states at least as long (they are
        newer than the history: the closer check), joins that one, which
        becomes the history. Far enough in time, a state can follow both: an
        absurd first state, the real stream dropped after it, must not stay."""
        for i in range(len(track.set_aside) - 1, -1, -1):
            old = track.set_aside[i]
            if len(old.stamps) > len(track.stamps) and \
                    self._continues(old.stamps[-1], old.states[-1], stamp, state):
                self._undo_reset(track, i)
                self._append(track, stamp, state)
                return True
        chain = self._chain_continued_by(track, stamp, state, longest=len(track.stamps))
        if chain is None:
            return False
        self._commit(track, chain + [(stamp, state)])
        return True

    def _commit(self, track: _Track, chain) -> None:
        """Start afresh (a reset) from states consistent with each other."""
        self._restart(track)
        for chain_stamp, chain_state in chain:
            self._append(track, chain_stamp, chain_state)

    def _append(self, track: _Track, stamp: int, state: np.ndarray) -> None:
        track.stamps.append(stamp)
        track.states.append(state.copy())
        track.accepted += 1
        track.chains.clear()
        if track.set_aside and len(track.stamps) >= CONFIRM_FRAMES:
            track.set_aside.clear()   # the current history is confirmed
        # Keep one sample before the window start (interpolation needs it), one spare
        # frame, and CATCH_UP_FRAMES more so that a late cycle can still answer the
        # frames it missed (predict_many).
        keep_from = stamp - self.window_ns - (2 + CATCH_UP_FRAMES) * int(self.frame_ns)
        while len(track.stamps) > 2 and track.stamps[1] <= keep_from:
            track.stamps.popleft()
            track.states.popleft()

    def _set_aside(self, track: _Track) -> None:
        if not track.stamps:
            return
        track.set_aside.append(_History(track.stamps, track.states, track.warm,
                                        track.warm_stamp))
        if len(track.set_aside) > MAX_SET_ASIDE:   # the shortest goes (the oldest of those)
            shortest = min(range(len(track.set_aside)), key=lambda i: len(track.set_aside[i].stamps))
            del track.set_aside[shortest]

    def _restart(self, track: _Track) -> None:
        """Start the history afresh, the old one set aside until the new one is confirmed."""
        self._set_aside(track)
        track.stamps, track.states = _buffer(), _buffer()
        track.warm = WarmStart(self.config.warm_start_shift)
        track.warm_stamp = None
        track.chains.clear()
        track.resets += 1

    def _undo_reset(self, track: _Track, index: int) -> None:
        """The stream went on from a history set aside: back to that one."""
        old = track.set_aside.pop(index)
        dropped = len(track.stamps)
        self._set_aside(track)
        track.stamps, track.states = old.stamps, old.states
        track.warm, track.warm_stamp = old.warm, old.warm_stamp
        track.chains.clear()
        track.resets_undone += 1
        track.last_drop = (f'{dropped} state(s) after a jump in time set aside: the stream went '
                           f'on from {track.stamps[-1]} ns')

    def _drop_too_fast(self, track: _Track, stamp: int, state: np.ndarray, why: str) -> bool:
        track.too_fast += 1
        track.last_drop = f'state stamped {stamp} ns is too fast for a person: {why}'
        chain = self._chain_continued_by(track, stamp, state) or []
        chain.append((stamp, state.copy()))
        track.chains.append(chain)   # the most recently extended last
        if len(track.chains) > MAX_CHAINS:
            track.chains.pop(0)
        if len(chain) < CONFIRM_FRAMES:
            return False
        # Consistent among themselves: the person is really there now.
        self._commit(track, chain)
        return True

    def ready(self, person: str = DEFAULT_PERSON) -> bool:
        """True once the buffer spans ``observed`` frames at the model rate (1 s)."""
        track = self._tracks.get(person)
        if track is None or not track.stamps:
            return False
        return track.stamps[-1] - track.stamps[0] >= self.window_ns - SNAP_NS

    def last_stamp(self, person: str = DEFAULT_PERSON) -> Optional[int]:
        track = self._tracks.get(person)
        return None if track is None or not track.stamps else int(track.stamps[-1])

    def stats(self, person: Optional[str] = None) -> Dict[str, int]:
        """Input counters of ``person``, or summed over everyone if None."""
        tracks = list(self._tracks.values()) if person is None else \
            [self._tracks[person]] if person in self._tracks else []
        total = _Track().counters()
        for track in tracks:
            for key, value in track.counters().items():
                total[key] += value
        return total

    def history(self, person: str = DEFAULT_PERSON) -> Tuple[np.ndarray, np.ndarray]:
        """(grid stamps (H,), URDF states (H, 66)) at the model rate, ending at the newest stamp."""
        with self._lock:
            if not self.ready(person):
                raise NotReadyError(self._not_ready_message(person))
            track = self._tracks[person]
            newest = track.stamps[-1]
            stamps = np.fromiter(track.stamps, np.int64, len(track.stamps))
            buffered = np.stack(track.states)
        offsets = np.round(np.arange(self.observed - 1, -1, -1) * self.frame_ns).astype(np.int64)
        grid = newest - offsets
        return grid, resample_states(stamps, buffered, grid)

    def pending_stamps(self, after_ns: Optional[int], person: str = DEFAULT_PERSON,
                       most: int = CATCH_UP_FRAMES) -> List[int]:
        """Buffered stamps newer than ``after_ns`` that a full history ends at
        (oldest first, the newest ``most`` of them): frames not answered yet."""
        with self._lock:
            track = self._tracks.get(person)
            if track is None or not track.stamps:
                return []
            first = track.stamps[0] + self.window_ns - SNAP_NS
            out = [s for s in track.stamps if s >= first and (after_ns is None or s > after_ns)]
        return [int(s) for s in out[-most:]]

    def late_stamps(self, after_ns: Optional[int], spacing_ns: int,
                    person: str = DEFAULT_PERSON) -> List[int]:
        """The pending stamps (see :meth:`pending_stamps`) a cycle that ran late
        still owes, at most one per ``spacing_ns`` (the prediction period): the
        frames of the cycles it missed, not every frame of a faster stream."""
        pending = self.pending_stamps(after_ns, person)
        return spaced_stamps(pending[:-1], after_ns, pending[-1] if pending else None, spacing_ns)

    def history_at(self, end_ns: int, person: str = DEFAULT_PERSON) -> np.ndarray:
        """URDF states (H, 66) at the model rate ending at buffered stamp ``end_ns``."""
        with self._lock:
            track = self._tracks.get(person)
            if track is None or not track.stamps or end_ns - track.stamps[0] < self.window_ns - SNAP_NS:
                raise NotReadyError(self._not_ready_message(person))
            stamps = np.fromiter(track.stamps, np.int64, len(track.stamps))
            buffered = np.stack(track.states)
        offsets = np.round(np.arange(self.observed - 1, -1, -1) * self.frame_ns).astype(np.int64)
        return resample_states(stamps, buffered, int(end_ns) - offsets)

    def predict_many(self, end_stamps_ns: Sequence[int], person: str = DEFAULT_PERSON,
                     now_ns: Optional[int] = None) -> List[Prediction]:
        """The network's prediction (no optimisation) for each of several end stamps
        of one person, in one batched pass: a cycle that ran late answers every
        frame it missed at the cost of about one prediction."""
        return self._predict_batch([(person, int(e)) for e in end_stamps_ns], now_ns)

    def predict_people(self, people: Optional[Sequence[str]] = None,
                       now_ns: Optional[int] = None) -> List[Prediction]:
        """The network's prediction of every ready person (default: all), at each
        one's newest stamp, in one batched pass (a step is bound by streaming the
        weights, so 8 people cost little more than one)."""
        people = self.people() if people is None else list(people)
        ends = [(p, self.last_stamp(p)) for p in people if self.ready(p)]
        return self._predict_batch(ends, now_ns)

    def _late_delta(self, person: str, end: int, horizon: int) -> Optional[np.ndarray]:
        """The last solved delta of ``person`` carried to a later end stamp as the
        next cycle's warm start is (``solver.warm_start_alignment``; None without
        one): a frame answered late keeps the correction of the newest solve
        instead of dropping back to the plain network."""
        with self._lock:
            track = self._tracks.get(person)
            if (not self.optimise or track is None or not track.warm.available
                    or track.warm_stamp is None or end < track.warm_stamp):
                return None
            init = track.warm.initial(
                horizon, shift=max(0, int(round((end - track.warm_stamp) / self.frame_ns))),
                alignment=self.config.solver.warm_start_alignment)
        return None if init is None or 'delta' not in init else \
            init['delta'].detach().cpu().double().numpy()

    def histories_at(self, wanted: Sequence[Tuple[str, int]]
                     ) -> Tuple[List[Tuple[str, int]], Optional[np.ndarray]]:
        """The (person, end stamp) pairs whose history is still buffered, and their
        exp-map histories (B, H, 66) (None if none is)."""
        ends, histories = [], []
        for person, end in wanted:
            try:
                histories.append(self.history_at(int(end), person))
                ends.append((person, int(end)))
            except NotReadyError:   # trimmed from the buffer meanwhile
                continue
        if not histories:
            return ends, None
        # One conversion for the whole batch: per person it cost about 2.7 ms (8 people:
        # a quarter of a batched cycle), and every element is converted on its own.
        return ends, state_layout.urdf_to_expmap(np.stack(histories), time_axis=1)

    def late_deltas(self, ends: Sequence[Tuple[str, int]]) -> List[Optional[np.ndarray]]:
        """The delta (horizon, 66) each late answer for (person, end stamp) carries,
        or None (the plain network), as :meth:`predict_many` would use now."""
        return [self._late_delta(person, int(end), self.horizon) for person, end in ends]

    def late_rows(self, deltas: Sequence[Optional[np.ndarray]],
                  length: Optional[int] = None) -> torch.Tensor:
        """The decoder rows (C', length, 66) of late answers with these deltas: each
        one's delta (zero for None, and zero past its horizon, which it cannot
        reach back into) and, if any has one, a zero row for each (the plain
        network beside it) in one pass of twice the batch: a step is bound by
        streaming the weights, so that costs about one pass, not two. What
        :meth:`late_answers` reads back."""
        length = self.horizon if length is None else int(length)
        rows = torch.zeros(len(deltas), length, STATE_DIM, dtype=torch.float64)
        for i, d in enumerate(deltas):
            if d is not None:
                rows[i, :d.shape[0]] = torch.as_tensor(d)
        return rows if all(d is None for d in deltas) else torch.cat((rows, torch.zeros_like(rows)))

    def late_answers(self, ends: Sequence[Tuple[str, int]], deltas, states: torch.Tensor,
                     predict_time: float, now_ns: Optional[int]) -> List[Prediction]:
        """Predictions of late answers from the states of their :meth:`late_rows`
        (with delta, then, if any has one, without), cut to the horizon."""
        count = len(ends)
        states = states[:, :self.horizon]
        network = states[count:2 * count] if states.shape[0] >= 2 * count else None
        future = states[:count]
        if network is not None:
            with self._lock:
                blends = [(None, None) if d is None or self._tracks.get(person) is None
                          else (self._tracks[person].state_mask, self._tracks[person].state_hold)
                          for (person, _), d in zip(ends, deltas)]
            if any(mask is not None for mask, _ in blends):
                from .optim.off_limb import blend_states
                future = future.clone()
                for i, (mask, hold) in enumerate(blends):
                    if mask is not None:
                        future[i] = blend_states(future[i], network[i], mask, hold)
        return self.batch_predictions(ends, future, network, deltas, predict_time, now_ns)

    def _predict_batch(self, wanted, now_ns: Optional[int]) -> List[Prediction]:
        ends, histories = self.histories_at(wanted)
        if not ends:
            return []
        return self._batch_pass(ends, histories, self.late_deltas(ends), now_ns)

    def _batch_pass(self, ends, histories: np.ndarray, deltas, now_ns: Optional[int]
                    ) -> List[Prediction]:
        """One batched pass for (person, end stamp) pairs, their histories and deltas."""
        start = time.perf_counter()
        rows = self.late_rows(deltas)
        with torch.no_grad():
            states = self.predictor.predict(
                np.concatenate([histories] * (rows.shape[0] // len(ends))), self.horizon, rows)
        predict_time = time.perf_counter() - start
        return self.late_answers(ends, deltas, states, predict_time, now_ns)

    def batch_predictions(self, ends: Sequence[Tuple[str, int]], future: torch.Tensor,
                          network: Optional[torch.Tensor], deltas: Sequence[Optional[np.ndarray]],
                          predict_time: float, now_ns: Optional[int]) -> List[Prediction]:
        """Predictions of a batched pass: ``future`` (B, T, 66) exp-map for the
        (person, end stamp) pairs, ``network`` the same without δ (None: no δ)."""
        future = future.detach().cpu().to(torch.float64)
        horizon = future.shape[1]
        with torch.no_grad():
            points = self.human.torch_key_points(future, 'expmap').numpy()
        urdf = state_layout.expmap_to_urdf(future.numpy())
        network_urdf = urdf if network is None else state_layout.expmap_to_urdf(network.numpy())
        steps = np.round(np.arange(1, horizon + 1) * self.frame_ns).astype(np.int64)
        out = []
        for i, (person, end) in enumerate(ends):
            age = 0.0 if now_ns is None else (int(now_ns) - end) / NS_PER_S
            reason = 'network (batched)' if deltas[i] is None else \
                'the newest solve\'s delta, carried on (batched, not re-solved)'
            goal_error = None if deltas[i] is None else end_of_horizon_goal_error(
                points[i], self.goal_key_index(person), self.goal(person))
            out.append(Prediction(person, end + steps, urdf[i], points[i], False, False, 0.0,
                                  predict_time, end, self.rate, age, reason=reason,
                                  network_states_urdf=network_urdf[i], goal_error=goal_error,
                                  delta_carried=deltas[i] is not None))
        return out

    def _not_ready_message(self, person: str) -> str:
        track = self._tracks.get(person)
        if track is None or not track.stamps:
            return f'no state of person {person!r} yet'
        span = (track.stamps[-1] - track.stamps[0]) / NS_PER_S
        return (f'person {person!r}: {span:.3f} s of history buffered, the network needs '
                f'{self.window_ns / NS_PER_S:.3f} s ({self.observed} frames at {self.rate:g} Hz)')

    # ------------------------------------------------------------ prediction
    def warm_up(self) -> None:
        """Run the network once and one L-BFGS step on a dummy problem.

        The first optimiser step of a process imports parts of torch lazily
        (seconds); doing it here keeps that out of the first cycle's budget.
        """
        history = np.zeros((self.observed, STATE_DIM))
        delta = torch.zeros(1, STATE_DIM, dtype=self.predictor.dtype, requires_grad=True)
        optimizer = torch.optim.LBFGS([delta], max_iter=1)

        def closure():
            optimizer.zero_grad()
            loss = self.predictor.predict(history, 1, delta).square().sum()
            loss.backward()
            return loss

        optimizer.step(closure)

    def step(self, now_ns: Optional[int] = None, person: str = DEFAULT_PERSON) -> Prediction:
        """Predict ``horizon`` frames of ``person`` (and optimise; see the module doc).

        ``now_ns`` (default: the newest stamp) only sets ``Prediction.age``.
        Raises :class:`NotReadyError` while :meth:`ready` is False.
        """
        return self.step_with_late(now_ns, (), person)[0]

    def step_with_late(self, now_ns: Optional[int], late_stamps: Sequence[int],
                       person: str = DEFAULT_PERSON) -> Tuple[Prediction, List[Prediction]]:
        """:meth:`step`, and the answers :meth:`predict_many` would give for
        ``late_stamps`` (earlier frames owed one), computed in the cycle's own
        network passes: their histories ride in its encoder pass and their rows in
        its first decoder pass (the solver's, when it optimises), which costs
        far less than a pass of their own. Where a cycle cannot carry them they
        get that pass after all; the answers are the same either way.

        That is the ``late_answer_mode`` ``'own_history'``. With ``'continued'``
        (the default) the frames less than the horizon behind this cycle's get
        the part of its prediction in their horizon instead, at no cost
        (:mod:`hmp_ros.late_answers`); only older ones take the passes."""
        grid, history_urdf = self.history(person)
        newest = int(grid[-1])
        continued_stamps, late_stamps = self.split_late_stamps(late_stamps, newest)
        with self._lock:
            track = self._tracks[person]
            goal, goal_index, scene = track.goal, track.goal_index, self.scene
        horizon = self.horizon
        history = state_layout.urdf_to_expmap(history_urdf, time_axis=0)
        late_ends, late_histories = self.histories_at([(person, int(s)) for s in late_stamps])
        # Read before this cycle's solve replaces the warm start, as predict_many would.
        late_deltas = self.late_deltas(late_ends)
        late_rows = self.late_rows(late_deltas) if late_ends else None

        start = time.perf_counter()
        rollout = self.predictor.prepare(history) if late_histories is None else \
            PreparedRollout(self.predictor, history, companions=late_histories)
        solving = self.optimise and (goal is not None or scene is not None)
        network = late_states = None
        if not solving:
            if late_rows is not None:
                # The person's own row (delta zero) beside the late frames' rows.
                with torch.no_grad():
                    own, late_states = rollout.rollout_with_companions(
                        torch.zeros(1, horizon, STATE_DIM), late_rows)
                network = own[0]
            else:
                network = rollout.predict(horizon)
            network = network.detach().cpu().to(torch.float64)
        predict_time = time.perf_counter() - start

        optimised = fell_back = warm_started = False
        warm_shift = 0
        solve_time, summary = 0.0, None
        reason = ''
        states = None
        if not self.optimise:
            reason = 'optimisation off'
        elif not solving:
            reason = 'no goal and no obstacles'
        else:
            # The network's own prediction comes out of the solver's first batched
            # pass (one row more), not from a rollout of its own: solve_time holds it.
            start = time.perf_counter()
            states, result, warm_started, network, late_states = self._solve(
                track, rollout, history, newest, horizon, scene, goal, goal_index, late_rows)
            warm_shift = track.warm.shift if warm_started else 0
            solve_time = time.perf_counter() - start
            summary = result.summary()
            if result.fell_back:
                fell_back, reason = True, f'solver fell back: {result.reason}'
            elif result.status == DEFERRED:
                reason = result.reason
            elif result.no_progress and states is not None:
                # The previous cycle's solution, evaluated now: optimised, not improved.
                optimised, reason = True, f'warm start kept, no step within the budget: ' \
                                          f'{result.reason}'
            elif result.no_progress:
                # The budget ended before the first step: publish the network's own
                # prediction rather than an unchecked start point.
                fell_back, reason = True, f'no progress within the budget: {result.reason}'
            else:
                optimised = True
        future = states if optimised else network
        if optimised and 'key_points' in result.aux:
            # The solver evaluated these states: their key points are in its result.
            key_points = result.aux['key_points'].detach().cpu().to(torch.float64).numpy()
        else:
            with torch.no_grad():
                key_points = self.human.torch_key_points(future, 'expmap').numpy()
        goal_error = end_of_horizon_goal_error(key_points, goal_index, goal)
        stamps = newest + np.round(np.arange(1, horizon + 1) * self.frame_ns).astype(np.int64)
        age = 0.0 if now_ns is None else (int(now_ns) - newest) / NS_PER_S
        prediction = Prediction(person, stamps, state_layout.expmap_to_urdf(future.numpy()),
                                key_points, optimised, fell_back, solve_time, predict_time,
                                newest, self.rate, age, warm_started, warm_shift, summary, reason,
                                state_layout.expmap_to_urdf(network.numpy()), goal_error)
        late = self._late_answers(late_ends, late_histories, late_deltas, late_states,
                                  predict_time, now_ns)
        return prediction, late + self.continued_answers(prediction, continued_stamps, now_ns)

    def split_late_stamps(self, stamps: Sequence[int], newest_ns: int
                          ) -> Tuple[List[int], List[int]]:
        """(late stamps a cycle's prediction of ``newest_ns`` answers, late stamps
        that need their own history), by :attr:`late_answer_mode`
        (:func:`hmp_ros.late_answers.split_late`)."""
        return late_answer_modes.split_late(stamps, newest_ns, self.horizon, self.frame_ns,
                                            self.late_answer_mode)

    def continued_answers(self, prediction: Prediction, stamps: Sequence[int],
                          now_ns: Optional[int] = None) -> List[Prediction]:
        """Late answers for ``stamps`` continued from ``prediction``, a cycle's
        prediction of a newer frame of the same person (:mod:`hmp_ros.late_answers`),
        oldest first, with their goal error to the person's goal."""
        if not stamps:
            return []
        person = prediction.person
        return late_answer_modes.continued_answers(prediction, stamps, self.horizon,
                                                   self.frame_ns, now_ns, self.goal(person),
                                                   self.goal_key_index(person))

    def _late_answers(self, ends, histories: Optional[np.ndarray], deltas,
                      states: Optional[torch.Tensor], predict_time: float,
                      now_ns: Optional[int]) -> List[Prediction]:
        """The answers of :meth:`step_with_late`'s late frames from the rows its
        passes carried, or from a pass of their own (the same deltas) when none did."""
        if not ends:
            return []
        if states is None:
            return self._batch_pass(ends, histories, deltas, now_ns)
        return self.late_answers(ends, deltas, states, predict_time, now_ns)

    def preparation_due(self, person: str = DEFAULT_PERSON) -> bool:
        """Whether the next cycle of ``person`` would linearise for want of fresh
        goal rows (their carried rows are ``solver.carried_cycles`` old, or
        missing) and :meth:`prepare` can give it some."""
        solver = self.config.solver
        with self._lock:
            track = self._tracks.get(person)
            if track is None or track.prepared is None or not solver.carries_goal_rows() \
                    or solver.method != 'gauss_newton':
                return False
            stamp, problem = track.prepared
            if stamp != track.warm_stamp or not track.warm.available \
                    or problem.human.goal is None:
                return False
            return track.warm.goal_rows is None or track.warm.goal_rows_age >= solver.carried_cycles

    def preparation_steps(self, person: str = DEFAULT_PERSON) -> bool:
        """Whether the preparation now due for ``person`` follows a deferred cold
        start, so that it takes the solve's first step as well (it then costs
        about a linearisation and a trial batch, not a linearisation)."""
        with self._lock:
            track = self._tracks.get(person)
            return track is not None and _prepares_deferred(track)

    def prepare(self, person: str = DEFAULT_PERSON) -> bool:
        """The preparation phase of a real-time iteration, for after a cycle's
        prediction is published: when :meth:`preparation_due`, the exact goal
        rows at the newest solution (one batched forward and backward pass, on
        that cycle's history) become the warm start's, so that the next cycle
        starts from them instead of linearising. After a deferred cold start
        it also takes the first step from them (:meth:`_prepare_deferred`), so
        that the deferral costs the next cycle no convergence. True when it ran."""
        if not self.preparation_due(person):
            return False
        with self._lock:
            track = self._tracks[person]
            stamp, problem = track.prepared
            delta = track.warm.initial(problem.horizon, shift=0)['delta']   # the solution
            deferred = _prepares_deferred(track)
        if deferred:
            return self._prepare_deferred(track, stamp, problem, delta)
        from .optim.gauss_newton import goal_rows_at

        started = time.perf_counter()
        rows = goal_rows_at(problem, delta, self.config.solver)
        if rows is not None:
            self.linearisation_time = time.perf_counter() - started
        with self._lock:
            if rows is None or track.warm_stamp != stamp:
                return False
            track.warm.set_goal_rows(rows)
            track.prepared = None      # once per solution
        return True

    def _prepare_deferred(self, track: _Track, stamp: int, problem: MotionProblem,
                          delta: torch.Tensor) -> bool:
        """The first iteration of a deferred cold solve (one exact linearisation,
        its trial batch, and the secant steps the budget holds), on the deferred
        cycle's history: its solution and rows become the warm start, as if the
        cycle had solved (``cold_start: solve``) but after publication."""
        from .optim.gauss_newton import solve_gauss_newton

        solver = dataclasses.replace(self.config.solver, max_iterations=1)
        init = {'delta': delta.to(problem.dtype)}
        result = solve_gauss_newton(problem, init, init, solver)
        if result.failed or result.goal_rows is None:
            return False
        with self._lock:
            if track.warm_stamp != stamp:
                return False
            goal = problem.human.goal
            self._keep_warm(track, problem, stamp, result.variables, result.goal_rows,
                            result.linearisations > 0, result.aux.get('key_points'),
                            problem.human.goal_index, goal)
            track.prepared = None      # once per solution
            track.deferred_stamp = None
        return True

    def _defers_cold_start(self, problem: MotionProblem) -> bool:
        """Whether a cold goal-only solve (no warm start, no rows) waits for the
        preparation phase (``solver.cold_start``; 'auto': when ``wall_time`` is
        set and :data:`COLD_SOLVE_LINEARISATIONS` linearisations, as last
        measured (:data:`LINEARISATION_ESTIMATE_S` until one is), would overrun it)."""
        solver = self.config.solver
        if solver.cold_start == 'solve' or solver.method != 'gauss_newton' \
                or not solver.carries_goal_rows():
            return False
        from .optim.gauss_newton import is_goal_only
        if not is_goal_only(problem, solver):
            return False
        if solver.cold_start == 'defer':
            return True
        if solver.wall_time is None:
            return False
        measured = self.linearisation_time
        if measured is None:
            measured = LINEARISATION_ESTIMATE_S
        return COLD_SOLVE_LINEARISATIONS * measured > solver.wall_time

    @staticmethod
    def _keep_warm(track: _Track, problem: MotionProblem, newest: int, variables, goal_rows,
                   linearised: bool, points: Optional[torch.Tensor], goal_index: int, goal) -> None:
        """A cycle's solution as the next cycle's warm start (with its goal point's
        track over the horizon), and as the preparation phase's next problem."""
        dims = 0 if goal is None else np.asarray(goal).size
        track.warm.update(variables, goal_rows, linearised,
                          None if points is None or not dims
                          else points[:, goal_index, :dims].detach())
        track.warm_stamp = newest
        track.prepared = (newest, problem)
        track.state_mask = None if problem.human is None else problem.human.state_mask
        track.state_hold = None if problem.human is None else problem.human.state_hold

    def _deferred(self, track: _Track, rollout, task: HumanTask, problem: MotionProblem,
                  newest: int, goal, goal_index: int, companions: Optional[torch.Tensor]):
        """:meth:`_solve` of a deferred cold start: the network's own prediction
        (one rollout, with the companion rows), its cost, and delta = 0 as the
        warm start whose rows :meth:`prepare` computes after publication."""
        started = time.perf_counter()
        horizon, dtype = problem.horizon, self.predictor.dtype
        zeros = torch.zeros(1, horizon, STATE_DIM, dtype=dtype)
        with torch.no_grad():
            if companions is not None:
                own, task.companion_states = rollout.rollout_with_companions(zeros, companions)
            else:
                own = rollout(zeros)
            states = own[0].detach()
            task.reference_states = states.clone()
            ev = problem.evaluate({'delta': zeros[0]}, human_states=states)
        cost = float(ev.total)
        self._keep_warm(track, problem, newest, {'delta': zeros[0]}, None, False,
                        ev.aux.get('key_points'), goal_index, goal)
        track.deferred_stamp = newest
        result = SolveResult(DEFERRED, 0, 1, time.perf_counter() - started, cost, cost, False,
                             'cold start deferred: the goal rows are prepared after this cycle, '
                             'the next one starts from them', {'delta': zeros[0]},
                             {k: float(v) for k, v in ev.terms.items()})
        network = states.cpu().to(torch.float64)
        return None, result, False, network, task.companion_states

    def _solve(self, track: _Track, rollout, history: np.ndarray, newest: int, horizon: int,
               scene: Optional[Scene], goal, goal_index: int,
               companions: Optional[torch.Tensor] = None):
        """(optimised states or None, SolveResult, warm-started, network prediction,
        states of the ``companions`` rows (HumanTask.companion_deltas) or None)."""
        predictor, human = self.predictor, self.human

        def key_points_fn(states: torch.Tensor) -> torch.Tensor:
            return human.torch_key_points(states, 'expmap')

        dtype = predictor.dtype
        with torch.no_grad():
            start_points = human.torch_key_points(
                torch.as_tensor(history[-1:], dtype=dtype), 'expmap')[0]
        task = HumanTask(rollout, key_points_fn, horizon, goal=goal, goal_index=goal_index,
                         start_points=start_points, batched=True,
                         base_travel=float(observed_base_travel(history)))
        task.companion_deltas = companions
        problem = MotionProblem(self.config, task, scene=scene, dtype=dtype)

        def network() -> torch.Tensor:
            # Filled in by the solver's first pass (Gauss-Newton), else one rollout.
            out = task.reference_states if task.reference_states is not None \
                else rollout.predict(horizon)
            return out.detach().cpu().to(torch.float64)

        init = None
        if track.warm.available and track.warm_stamp is not None:
            # Frames the history advanced since the cycle that produced the warm start.
            track.warm.shift = max(0, int(round((newest - track.warm_stamp) / self.frame_ns)))
            init = track.warm.initial(horizon, alignment=self.config.solver.warm_start_alignment)
        rows = None if init is None else \
            track.warm.initial_goal_rows(horizon, max_age=self.config.solver.carried_cycles,
                                         alignment=self.config.solver.warm_start_alignment)
        point = None if rows is None else track.warm.initial_goal_point()
        if init is None and self._defers_cold_start(problem):
            return self._deferred(track, rollout, task, problem, newest, goal, goal_index,
                                  companions)
        result = problem.solve(init, goal_rows=rows, goal_point=point)
        if result.fell_back:
            track.warm.reset()
            track.warm_stamp = None
            return None, result, init is not None, network(), task.companion_states
        # No step within the budget from a warm start: that start point, the previous
        # cycle's solution evaluated on this cycle's history and goal, is kept.
        kept = result.no_progress and init is not None and 'states' in result.aux
        if result.no_progress and not kept:
            return None, result, init is not None, network(), task.companion_states
        self._keep_warm(track, problem, newest, result.variables, result.goal_rows,
                        result.linearisations > 0, result.aux.get('key_points'), goal_index, goal)
        return (result.aux['states'].detach().cpu().to(torch.float64), result, init is not None,
                network(), task.companion_states)
