"""The replay-evaluation core against hand-made predictions and plans on a real shipped bag."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmp_ros.bag_io import read_human_bag
from hmp_ros.dataset import load_motions
from hmp_ros.evaluation.forecast import HORIZONS_MS, run_forecast
from hmp_ros.evaluation.methods import default_model_path, forecasters
from hmp_ros.evaluation.report import format_table
from hmp_ros.live_evaluation import (LiveEvaluation, format_live, latency_summary,
                                     offline_network_forecast)
from hmp_ros.sample_bags import shipped_walking_bags
from hmp_ros.skeleton import KEY_POINT_INDEX

OBSERVED, LONGEST = 30, 30
FRAME_NS = round(1e9 / 30)
TIMES = np.round(np.arange(1, LONGEST + 1) * (1e9 / 30)).astype(np.int64)  # the predictor's


@pytest.fixture(scope='module')
def recording():
    return read_human_bag(shipped_walking_bags()[0])


def evaluation(recording, **kwargs):
    live = LiveEvaluation.from_recording(recording, **kwargs)
    for stamp in recording.stamps_ns:
        live.frame_published(int(stamp), int(stamp) + 10**12)   # wall = stamp + 1000 s
    return live


def true_future(recording, end):
    return recording.states[end + 1:end + 1 + LONGEST]


def feed(live, recording, ends, shift=(0.0, 0.0, 0.0), network=False, delay_ns=0):
    for end in ends:
        states = true_future(recording, end).copy()
        states[:, :3] += shift
        stamp = int(recording.stamps_ns[end])
        live.trajectory_received(stamp, TIMES[:len(states)], states,
                                 stamp + 10**12 + delay_ns, network=network)


def scorable(recording, stride=1):
    return list(range(OBSERVED - 1, len(recording) - LONGEST, stride))


def test_the_true_future_scores_zero_and_baselines_do_not(recording):
    live = evaluation(recording)
    ends = scorable(recording, 7)
    feed(live, recording, ends)
    report = live.report()
    assert report['experiment'] == 'forecast' and report['horizons_ms'] == list(HORIZONS_MS)
    assert report['n_windows'] == len(ends) and report['files'] == [recording.path.stem]
    assert report['split'] == 'test'
    assert list(report['methods']) == ['zero_velocity', 'constant_velocity', 'network']
    np.testing.assert_allclose(report['methods']['network']['body'], 0.0, atol=1e-9)
    np.testing.assert_allclose(report['methods']['network']['wrist'], 0.0, atol=1e-9)
    # A walking person: holding still is wrong by metres at 1 s (summed over 9 joints).
    assert report['methods']['zero_velocity']['body'][-1] > 3.0
    assert report['live']['window_stamps_ns'] == [int(recording.stamps_ns[e]) for e in ends]
    format_table(report)  # the report has the `hmp evaluate` layout


def test_a_shifted_future_scores_the_shift(recording):
    live = evaluation(recording)
    feed(live, recording, scorable(recording, 5), shift=(0.03, -0.04, 0.0))   # 5 cm
    methods = live.report()['methods']
    np.testing.assert_allclose(methods['network']['body'], 9 * 0.05, atol=1e-9)
    np.testing.assert_allclose(methods['network']['wrist'], 0.05, atol=1e-9)


def test_a_future_ahead_by_one_frame_scores_like_hand_computed_errors(recording):
    """Frame k of the prediction is the truth at k + 1: errors are one-frame displacements."""
    live = evaluation(recording)
    ends = scorable(recording, 11)[:-1]
    for end in ends:
        states = recording.states[end + 2:end + 2 + LONGEST]
        live.trajectory_received(int(recording.stamps_ns[end]), TIMES, states, 0)
    got = live.report()['methods']['network']
    points = live.human.key_points(recording.states)
    frames = np.array([4, 8, 11, 15, 19, 23, 26, 30])      # 125 ms .. 1 s at 30 Hz
    steps = np.stack([np.linalg.norm(points[e + frames + 1] - points[e + frames], axis=-1)
                      for e in ends])                       # (W, 8, 9)
    np.testing.assert_allclose(got['body'], steps.mean(axis=0).sum(axis=-1), rtol=1e-9)
    np.testing.assert_allclose(got['wrist'], steps[:, :, KEY_POINT_INDEX['rWrist']].mean(axis=0),
                               rtol=1e-9)


def test_network_and_optimised_are_told_apart_by_the_network_topic(recording):
    live = evaluation(recording)
    ends = scorable(recording, 4)
    both, only_published = ends[::2], ends[1::2]
    # The optimised (published) trajectory arrives first, the network one later.
    feed(live, recording, both, shift=(0.1, 0.0, 0.0))
    feed(live, recording, only_published)
    feed(live, recording, both, network=True)
    report = live.report()
    assert report['live']['windows'] == {'network': len(ends), 'optimised': len(both)}
    assert report['live']['optimised_stamps_ns'] == [int(recording.stamps_ns[e]) for e in both]
    np.testing.assert_allclose(report['methods']['network']['body'], 0.0, atol=1e-9)
    np.testing.assert_allclose(report['methods']['optimised']['body'], 0.9, atol=1e-9)
    assert report['n_windows'] == len(ends)


def test_windows_that_cannot_be_scored_are_skipped_and_counted(recording):
    live = evaluation(recording)
    last = len(recording) - 1
    feed(live, recording, [OBSERVED - 1, 40])                  # scored
    feed(live, recording, [last - 10])                         # future past the end
    live.trajectory_received(int(recording.stamps_ns[10]), TIMES, true_future(recording, 10), 0)
    live.trajectory_received(int(recording.stamps_ns[50]) + 7, TIMES,   # no such frame
                             true_future(recording, 50), 0)
    live.trajectory_received(int(recording.stamps_ns[60]), TIMES[:10],  # too short for 1 s
                             true_future(recording, 60)[:10], 0)
    # A late answer continued from the cycle two frames on: its points start at the
    # third frame (the two before were observed when it was made), whole to 1 s.
    live.trajectory_received(int(recording.stamps_ns[70]), TIMES[2:],
                             true_future(recording, 70)[2:], 0)
    assert not live.trajectory_received(int(recording.stamps_ns[40]), TIMES,  # repeat
                                        true_future(recording, 40), 0)
    report = live.report()
    assert report['n_windows'] == 2
    assert report['live']['skipped'] == {'beyond_end': 1, 'short_history': 1,
                                         'unknown_stamp': 1, 'short_prediction': 1,
                                         'continued': 1}
    assert report['live']['duplicates'] == {'predicted': 1}
    assert 'skipped' in report['live']['beyond_end']


def test_baselines_and_offline_network_match_hmp_evaluate(recording):
    """Windows every 10 frames from the start are exactly ``hmp evaluate``'s windows."""
    checkpoint = default_model_path()
    assert checkpoint is not None
    offline = run_forecast(load_motions([recording.path], progress=False),
                           forecasters(checkpoint), stride=10)
    live = evaluation(recording)
    ends = list(range(OBSERVED - 1, len(recording) - LONGEST, 10))
    assert len(ends) == offline['n_windows']
    feed(live, recording, ends)
    report = live.report()
    for name in ('zero_velocity', 'constant_velocity'):
        for row in ('body', 'wrist'):
            np.testing.assert_allclose(report['methods'][name][row],
                                       offline['methods'][name][row], rtol=1e-9)
    network = offline_network_forecast(live, checkpoint, report['live']['window_stamps_ns'])
    assert network['n_windows'] == len(ends)
    for row in ('body', 'wrist'):
        np.testing.assert_allclose(network['methods']['network'][row],
                                   offline['methods']['network'][row], rtol=1e-6)
    with pytest.raises(ValueError, match='beyond_end'):
        offline_network_forecast(live, checkpoint, [int(recording.stamps_ns[-1])])


def test_answered_fraction_and_latency(recording):
    live = evaluation(recording)
    eligible = list(range(OBSERVED - 1, len(recording)))       # after the first second
    answered = eligible[::2]
    for i, end in enumerate(answered):                         # past the end: still answers
        stamp = int(recording.stamps_ns[end])
        live.trajectory_received(stamp, TIMES[:3], recording.states[:3],
                                 stamp + 10**12 + (4_000_000 if i % 4 else 8_000_000))
    timing = live.report()['live']
    assert timing['frames_published'] == len(recording)
    assert timing['frames_after_first_second'] == len(eligible)
    assert timing['answered_frames'] == len(answered)
    assert timing['answered_fraction'] == pytest.approx(len(answered) / len(eligible))
    latency = timing['latency']['trajectory']
    assert latency['n'] == len(answered)
    assert latency['max_ms'] == pytest.approx(8.0)
    assert latency['p50_ms'] == pytest.approx(4.0) and latency['p95_ms'] == pytest.approx(8.0)
    assert timing['latency']['plan'] == latency_summary([])
    assert 'answered' in format_live(live.report())


def plan_at(recording, end, positions, frame_id='world', wall_ns=0):
    stamp = int(recording.stamps_ns[end])
    stamps = stamp + np.round(np.arange(len(positions)) * (1e9 / 30)).astype(np.int64)
    return frame_id, stamp, stamps, np.asarray(positions, dtype=np.float64), wall_ns


def brute_force_clearance(live, recording, end, positions, radius):
    best = math.inf
    points = live.human.key_points(recording.states)
    for k, (x, y, _) in enumerate(positions):
        if end + k >= len(recording):
            break
        for p in points[end + k]:
            best = min(best, math.hypot(p[0] - x, p[1] - y))
    return best - radius


def test_plans_are_scored_against_the_true_future(recording):
    live = evaluation(recording, robot_radius=0.25, safety_distance=0.2)
    points = live.human.key_points(recording.states)
    n = 31                                           # the current pose and 30 steps
    # 1: the robot stands 3 m to the side of the person's path: clear.
    heading = points[70, 0, :2] - points[40, 0, :2]
    side = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
    far = np.tile(np.append(points[40, 0, :2] + 3.0 * side, 0.0), (n, 1))
    # 2: the robot drives through the person's pelvis at pose 12: a collision.
    through = far.copy()
    through[12, :2] = points[60 + 12, 0, :2]
    # 3: partly past the end of the bag: scored on the poses inside.
    tail_end = len(recording) - 10
    tail = np.tile(np.append(points[tail_end, 0, :2] + 0.8 * side, 0.0), (n, 1))
    live.plan_received(*plan_at(recording, 40, far, wall_ns=int(recording.stamps_ns[40])
                                + 10**12 + 20_000_000))
    live.plan_received(*plan_at(recording, 60, through))
    live.plan_received(*plan_at(recording, tail_end, tail))
    assert not live.plan_received(*plan_at(recording, 70, far, frame_id='map'))
    beyond = plan_at(recording, 0, far)
    assert live.plan_received(beyond[0], beyond[1], beyond[2] + 10**11, beyond[3], 0)
    plan = live.report()['live']['robot_plan']
    assert plan['received'] == 4 and plan['scored'] == 3
    assert plan['skipped'] == {'beyond_end': 1} and plan['rejected_wrong_frame'] == 1
    assert plan['collisions'] == 1
    assert plan['min_distance'] == pytest.approx(-0.25, abs=1e-12)   # on the pelvis
    _, clearances, _ = live.plan_clearances()
    expected = [brute_force_clearance(live, recording, e, p, 0.25)
                for e, p in ((40, far), (60, through), (tail_end, tail))]
    np.testing.assert_allclose(clearances, expected, rtol=1e-12)
    assert clearances[0] > 2.0 and clearances[2] > 0.0
    assert plan['mean_min_distance'] == pytest.approx(np.mean(expected))
    assert live.report()['live']['latency']['plan']['max_ms'] == pytest.approx(20.0)


def test_bad_input_is_refused(recording):
    with pytest.raises(ValueError, match='strictly increasing'):
        LiveEvaluation(recording.stamps_ns[::-1], recording.states)
    with pytest.raises(ValueError, match='shape'):
        LiveEvaluation(recording.stamps_ns, recording.states[:, :10])
    with pytest.raises(ValueError, match='robot_radius'):
        LiveEvaluation(recording.stamps_ns, recording.states, robot_radius=-1.0)
    live = LiveEvaluation.from_recording(recording)
    with pytest.raises(ValueError, match='shape'):
        live.trajectory_received(0, TIMES, recording.states[:5], 0)
    with pytest.raises(ValueError, match='finite'):
        bad = recording.states[:30].copy()
        bad[3, 3] = np.nan
        live.trajectory_received(0, TIMES, bad, 0)
    with pytest.raises(ValueError, match='positions'):
        live.plan_received('world', 0, np.arange(3), np.zeros((2, 3)), 0)
    empty = live.report()
    assert empty['n_windows'] == 0 and empty['methods'] == {}
    assert empty['live']['answered_fraction'] is None
