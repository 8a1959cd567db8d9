"""Answers to frames a cycle missed: how a late frame gets its prediction.

A cycle that takes longer than the prediction period leaves frames without
an answer; the next cycle answers its newest frame and owes one to each of
those (:meth:`hmp_ros.online.OnlinePredictor.late_stamps`). Two ways to
answer them (``OnlinePredictor(late_answer_mode=...)``, the node's ``late_answers``):

``'continued'`` (the default): a late frame k gets the part of the newest
cycle's prediction (made at frame n > k) that lies in k's horizon, the frames
n + 1 .. k + T. The m = n - k frames between k and n are observed by then, not
predicted, so they are left out: the answer's first point is m + 1 frames
after k, and its ``time_from_start`` says so to any consumer. It costs nothing
(no history of its own to encode, no rows in the cycle's passes) and it is the
newest optimised prediction of those frames. ``Prediction.continued_from_ns``
is the cycle's frame.

``'own_history'``: each late frame's own history, rolled out with the newest
solve's delta (carried as a warm start is) in the cycle's own passes: every
answer a forecast from its own frame's history, as an evaluation that scores
every frame wants. On a 2-core CPU each such frame adds about a third of a
pass to the cycle (``benchmarks/late_answer_cycles.py`` on the probe's walks:
with two owed frames a goal cycle's prediction and solve took 19.7 and
50.6 ms at the median, against 10.1 and 34.9 ms continued), so a cycle that
runs late gets later and owes more frames.

Frames more than the horizon behind the cycle have no predicted frame left
in their horizon; they get their own history in either mode.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, List, Optional, Sequence, Tuple

import numpy as np

from .goal_error import end_of_horizon_goal_error

if TYPE_CHECKING:       # online imports this module
    from .online import Prediction

LATE_ANSWER_MODES = ('continued', 'own_history')


def check_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`LATE_ANSWER_MODES`, else ValueError."""
    if mode not in LATE_ANSWER_MODES:
        raise ValueError(f'the late answer mode must be one of {LATE_ANSWER_MODES}, got {mode!r}')
    return mode


def frames_behind(stamp_ns: int, newest_ns: int, frame_ns: float) -> int:
    """Whole model frames from ``stamp_ns`` to ``newest_ns`` (rounded)."""
    return int(round((int(newest_ns) - int(stamp_ns)) / frame_ns))


def split_late(stamps: Sequence[int], newest_ns: int, horizon: int, frame_ns: float,
               mode: str) -> Tuple[List[int], List[int]]:
    """(stamps a newer cycle's prediction can continue, stamps that need their own
    history): with ``'continued'`` the first are those 1 .. horizon - 1 frames behind
    ``newest_ns``; with ``'own_history'`` there are none."""
    if check_mode(mode) == 'own_history':
        return [], [int(s) for s in stamps]
    near, far = [], []
    for stamp in stamps:
        behind = frames_behind(stamp, newest_ns, frame_ns)
        (near if 1 <= behind < horizon else far).append(int(stamp))
    return near, far


def continued(prediction: 'Prediction', stamp_ns: int, horizon: int, frame_ns: float,
              now_ns: Optional[int] = None, goal: Optional[np.ndarray] = None,
              goal_index: Optional[int] = None) -> 'Prediction':
    """The answer to late frame ``stamp_ns`` continued from ``prediction`` (a
    :class:`~hmp_ros.online.Prediction` of a newer frame): its frames up to
    ``stamp_ns`` + ``horizon`` frames. ``goal`` / ``goal_index``: the goal the
    answer's ``goal_error`` is measured to (the newest one; None: no error)."""
    behind = frames_behind(stamp_ns, prediction.last_stamp_ns, frame_ns)
    keep = min(int(horizon), prediction.horizon) - behind
    if behind < 1 or keep < 1:
        raise ValueError(f'frame {stamp_ns} is {behind} frames behind the prediction of '
                         f'{prediction.last_stamp_ns}: nothing of it lies in a {horizon}-frame '
                         'horizon after the frame')
    key_points = prediction.key_points[:keep]
    goal_error = None if goal_index is None else \
        end_of_horizon_goal_error(key_points, goal_index, goal)
    network = prediction.network_states_urdf
    return dataclasses.replace(
        prediction, stamps_ns=prediction.stamps_ns[:keep],
        states_urdf=prediction.states_urdf[:keep],
        key_points=key_points, solve_time=0.0, predict_time=0.0, last_stamp_ns=int(stamp_ns),
        age=0.0 if now_ns is None else (int(now_ns) - int(stamp_ns)) / 1e9,
        warm_started=False, warm_shift=0, solver=None,
        reason=f'continued from the prediction of {prediction.last_stamp_ns} '
               f'({behind} observed frames left out)',
        network_states_urdf=None if network is None else network[:keep], goal_error=goal_error,
        continued_from_ns=int(prediction.last_stamp_ns))


def continued_answers(prediction: 'Prediction', stamps: Sequence[int], horizon: int,
                      frame_ns: float, now_ns: Optional[int] = None,
                      goal: Optional[np.ndarray] = None,
                      goal_index: Optional[int] = None) -> List['Prediction']:
    """:func:`continued` for each of ``stamps`` (oldest first)."""
    return [continued(prediction, s, horizon, frame_ns, now_ns, goal, goal_index)
            for s in sorted(int(s) for s in stamps)]
