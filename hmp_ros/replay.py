"""Replay schedule of a recording: which frame is due when (ROS-free).

The bag player node polls :meth:`ReplaySchedule.due` from a timer with its
clock's time; the schedule is absolute against the start time, so a late
timer tick catches up instead of drifting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

# Gap between the last frame and the first of the next loop when the
# recording has a single frame (no interval to take it from).
SINGLE_FRAME_PERIOD_NS = 1_000_000_000


@dataclass(frozen=True)
class ReplayFrame:
    """One frame to publish: recording ``index`` with its output ``stamp_ns``."""

    index: int
    stamp_ns: int
    loop: int


class ReplaySchedule:
    """Frame timing of a recording played at ``rate_scale`` times real time.

    Frame ``i`` of loop ``k`` is due ``(t_i - t_0 + k * period) / rate_scale``
    after :meth:`start`, where ``period`` is the recording's duration plus its
    median frame interval. Looped frames are stamped ``t_i + k * period`` so
    stamps keep increasing across loops.
    """

    def __init__(self, stamps_ns: Sequence[int], rate_scale: float = 1.0, loop: bool = False):
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if stamps.ndim != 1 or stamps.size == 0:
            raise ValueError('a replay needs at least one stamp')
        if np.any(np.diff(stamps) <= 0):
            raise ValueError('replay stamps must be strictly increasing')
        rate = float(rate_scale)
        if not np.isfinite(rate) or rate <= 0.0:
            raise ValueError(f'rate_scale must be a positive number, got {rate_scale!r}')
        self._stamps = stamps
        self._offsets = stamps - stamps[0]
        self.rate_scale = rate
        self.loop = bool(loop)
        steps = np.diff(stamps)
        self.median_step_ns = int(np.median(steps)) if steps.size else SINGLE_FRAME_PERIOD_NS
        self.period_ns = int(self._offsets[-1]) + self.median_step_ns
        self._start_ns: Optional[int] = None
        self._next = 0  # frames handed out so far, across loops

    def __len__(self) -> int:
        return int(self._stamps.size)

    @property
    def started(self) -> bool:
        return self._start_ns is not None

    @property
    def finished(self) -> bool:
        """True once every frame was handed out (never when looping)."""
        return not self.loop and self._next >= self._stamps.size

    @property
    def emitted(self) -> int:
        """Frames handed out so far (all loops)."""
        return self._next

    @property
    def tick_ns(self) -> int:
        """A timer period that keeps latency below one frame interval:
        the smallest interval at this rate, clamped to [1 ms, 100 ms]."""
        steps = np.diff(self._stamps)
        smallest = int(steps.min()) if steps.size else SINGLE_FRAME_PERIOD_NS
        return int(min(max(smallest / self.rate_scale, 1e6), 1e8))

    def start(self, now_ns: int) -> None:
        """Begin playback at clock time ``now_ns``; the first frame is due then."""
        if self.started:
            raise RuntimeError('replay already started')
        self._start_ns = int(now_ns)

    def _due_at(self, n: int) -> int:
        """Clock time at which the ``n``-th frame overall is due."""
        loop, index = divmod(n, self._stamps.size)
        offset = int(self._offsets[index]) + loop * self.period_ns
        return self._start_ns + int(round(offset / self.rate_scale))

    def next_due_ns(self) -> Optional[int]:
        """Clock time of the next frame, or None when finished."""
        if not self.started:
            raise RuntimeError('call start() first')
        return None if self.finished else self._due_at(self._next)

    def due(self, now_ns: int, limit: Optional[int] = None) -> List[ReplayFrame]:
        """Frames due at clock time ``now_ns`` not handed out before, in order;
        at most ``limit`` (the rest stay due, so a stalled caller can spread
        the catch-up over several calls)."""
        if not self.started:
            raise RuntimeError('call start() first')
        frames: List[ReplayFrame] = []
        while (
            not self.finished
            and (limit is None or len(frames) < limit)
            and self._due_at(self._next) <= now_ns
        ):
            loop, index = divmod(self._next, self._stamps.size)
            stamp = int(self._stamps[index]) + loop * self.period_ns
            frames.append(ReplayFrame(index=index, stamp_ns=stamp, loop=loop))
            self._next += 1
        return frames
