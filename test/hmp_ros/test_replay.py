"""Replay schedule: which frames are due when, without ROS."""

import numpy as np
import pytest

from hmp_ros.replay import SINGLE_FRAME_PERIOD_NS, ReplaySchedule

MS = 1_000_000
# Irregular recording: 0, 10, 30, 60 ms after t0.
STAMPS = [5_000 * MS, 5_010 * MS, 5_030 * MS, 5_060 * MS]


def drain(schedule, times):
    """Frames handed out at each clock time, as (time, index, stamp) tuples."""
    return [(t, f.index, f.stamp_ns) for t in times for f in schedule.due(t)]


def test_frames_follow_the_recorded_timing():
    s = ReplaySchedule(STAMPS)
    s.start(100 * MS)
    assert s.next_due_ns() == 100 * MS
    got = drain(s, [99 * MS, 100 * MS, 109 * MS, 110 * MS, 129 * MS, 131 * MS])
    assert got == [
        (100 * MS, 0, STAMPS[0]),
        (110 * MS, 1, STAMPS[1]),
        (131 * MS, 2, STAMPS[2]),
    ]
    assert not s.finished and s.next_due_ns() == 160 * MS
    assert drain(s, [160 * MS]) == [(160 * MS, 3, STAMPS[3])]
    assert s.finished and s.next_due_ns() is None
    assert s.due(10_000 * MS) == []
    assert s.emitted == 4


def test_late_poll_catches_up_in_order_without_drift():
    s = ReplaySchedule(STAMPS)
    s.start(0)
    assert [f.index for f in s.due(45 * MS)] == [0, 1, 2]
    # The schedule stays anchored at start: frame 3 is still due at 60 ms.
    assert s.due(59 * MS) == [] and [f.index for f in s.due(60 * MS)] == [3]


def test_limit_spreads_a_burst():
    s = ReplaySchedule(STAMPS)
    s.start(0)
    assert [f.index for f in s.due(1_000 * MS, limit=2)] == [0, 1]
    assert [f.index for f in s.due(1_000 * MS, limit=2)] == [2, 3]
    assert s.finished


@pytest.mark.parametrize('rate', [0.5, 2.0, 4.0])
def test_rate_scale(rate):
    s = ReplaySchedule(STAMPS, rate_scale=rate)
    s.start(0)
    due_times = []
    while not s.finished:
        t = s.next_due_ns()
        due_times.append(t)
        assert s.due(t - 1) == []  # not a nanosecond early
        assert len(s.due(t)) == 1
    offsets = np.asarray(STAMPS) - STAMPS[0]
    np.testing.assert_allclose(due_times, offsets / rate, atol=1)


def test_loop_continues_with_increasing_stamps():
    s = ReplaySchedule(STAMPS, loop=True)
    assert s.period_ns == 60 * MS + 20 * MS  # duration + median interval (10, 20, 30)
    s.start(0)
    frames = s.due(200 * MS)  # loop 2 starts at 160 ms: 160, 170, 190 are due
    assert [(f.index, f.loop) for f in frames] == [
        (0, 0), (1, 0), (2, 0), (3, 0), (0, 1), (1, 1), (2, 1), (3, 1), (0, 2), (1, 2), (2, 2)]
    stamps = [f.stamp_ns for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert frames[4].stamp_ns == STAMPS[0] + s.period_ns
    assert not s.finished


def test_single_frame_recording():
    s = ReplaySchedule([7], loop=True)
    assert s.period_ns == SINGLE_FRAME_PERIOD_NS
    s.start(0)
    assert [f.stamp_ns for f in s.due(2 * SINGLE_FRAME_PERIOD_NS)] == [
        7, 7 + SINGLE_FRAME_PERIOD_NS, 7 + 2 * SINGLE_FRAME_PERIOD_NS]
    once = ReplaySchedule([7])
    once.start(0)
    assert len(once.due(0)) == 1 and once.finished


def test_tick_is_clamped():
    assert ReplaySchedule(STAMPS).tick_ns == 10 * MS
    assert ReplaySchedule(STAMPS, rate_scale=100.0).tick_ns == 1 * MS
    assert ReplaySchedule([0, 10_000 * MS]).tick_ns == 100 * MS


@pytest.mark.parametrize('stamps, rate, match', [
    ([], 1.0, 'at least one'),
    ([0, 0], 1.0, 'strictly increasing'),
    ([0, 2, 1], 1.0, 'strictly increasing'),
    ([0, 1], 0.0, 'positive'),
    ([0, 1], -1.0, 'positive'),
    ([0, 1], float('nan'), 'positive'),
])
def test_bad_schedules(stamps, rate, match):
    with pytest.raises(ValueError, match=match):
        ReplaySchedule(stamps, rate_scale=rate)


def test_must_start_once_before_polling():
    s = ReplaySchedule(STAMPS)
    with pytest.raises(RuntimeError, match='start'):
        s.due(0)
    s.start(0)
    with pytest.raises(RuntimeError, match='already'):
        s.start(1)
