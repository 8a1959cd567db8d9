"""Late answers continued from a newer cycle (hmp_ros.late_answers), on made-up predictions."""

import numpy as np
import pytest

from hmp_ros import late_answers
from hmp_ros.online import Prediction

FRAME_NS = 1e9 / 30


def prediction(newest, horizon=5):
    steps = np.round(np.arange(1, horizon + 1) * FRAME_NS).astype(np.int64)
    states = np.arange(horizon * 66, dtype=np.float64).reshape(horizon, 66)
    points = np.arange(horizon * 27, dtype=np.float64).reshape(horizon, 9, 3)
    return Prediction('p', newest + steps, states, points, True, False, 0.02, 0.01, newest, 30.0,
                      solver={'status': 'time_budget'}, network_states_urdf=states + 1.0)


def test_split_by_how_far_behind_and_by_mode():
    newest = 10**12
    stamps = [newest - round(k * FRAME_NS) for k in (6, 5, 4, 1)]
    near, far = late_answers.split_late(stamps, newest, 5, FRAME_NS, 'continued')
    assert near == stamps[2:] and far == stamps[:2]
    assert late_answers.split_late(stamps, newest, 5, FRAME_NS, 'own_history') == ([], stamps)
    with pytest.raises(ValueError, match='late answer mode'):
        late_answers.split_late(stamps, newest, 5, FRAME_NS, 'latest')


def test_a_continued_answer_is_the_newer_predictions_frames_in_its_horizon():
    newest = 10**12
    cycle = prediction(newest)
    stamp = newest - round(2 * FRAME_NS)
    answer = late_answers.continued(cycle, stamp, 5, FRAME_NS, now_ns=newest + 10**7,
                                    goal=np.zeros(3), goal_index=1)
    assert answer.last_stamp_ns == stamp and answer.continued_from_ns == newest
    assert answer.horizon == 3 and answer.optimised and answer.solver is None
    np.testing.assert_array_equal(answer.stamps_ns, cycle.stamps_ns[:3])
    np.testing.assert_array_equal(answer.states_urdf, cycle.states_urdf[:3])
    np.testing.assert_array_equal(answer.network_states_urdf, cycle.network_states_urdf[:3])
    # the first point is three frames after the late frame: the two between were observed
    assert answer.time_from_start_ns[0] == cycle.stamps_ns[0] - stamp
    assert round(answer.time_from_start_ns[0] / FRAME_NS) == 3
    assert answer.age == pytest.approx((newest + 10**7 - stamp) / 1e9)
    assert answer.goal_error == pytest.approx(np.linalg.norm(cycle.key_points[2, 1]))
    assert '2 observed frames' in answer.reason
    # the answers of several frames come oldest first
    older = newest - round(4 * FRAME_NS)
    got = late_answers.continued_answers(cycle, [stamp, older], 5, FRAME_NS)
    assert [p.last_stamp_ns for p in got] == [older, stamp] and got[0].horizon == 1


def test_nothing_to_continue_is_an_error():
    newest = 10**12
    cycle = prediction(newest)
    for behind in (0, 5, 7):
        with pytest.raises(ValueError, match='nothing of it lies'):
            late_answers.continued(cycle, newest - round(behind * FRAME_NS), 5, FRAME_NS)
