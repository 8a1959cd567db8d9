"""OnlinePredictor without ROS: buffering, resampling, prediction, delta optimisation."""

import numpy as np
import pytest
import torch

from hmp_ros import state as state_layout
from hmp_ros.kinematics import HumanModel
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.online import (MAX_HORIZON, NotReadyError, OnlinePredictor, resample_states)
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.optim.off_limb import blend_states
from hmp_ros.scene.primitives import Scene, Sphere
from hmp_ros.skeleton import KEY_POINT_INDEX, STATE_DIM
from hmp_ros.synth import synthesize
from tiny_checkpoint import save_tiny_checkpoint, strided_windows

RATE = 30.0
FRAME_NS = 1e9 / RATE
T0 = 5_000_000_000
RWRIST = KEY_POINT_INDEX['rWrist']


def stamps_at(n, rate=RATE, t0=T0):
    return t0 + np.round(np.arange(n) * 1e9 / rate).astype(np.int64)


@pytest.fixture(scope='module')
def motion():
    return synthesize(8.0, seed=3, rate=RATE)  # (241, 66) URDF states


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory, motion):
    """A tiny real network (hidden 16), saved and loaded with the project's checkpoint API."""
    windows = strided_windows(state_layout.urdf_to_expmap(motion, time_axis=0), 15)
    return save_tiny_checkpoint(tmp_path_factory.mktemp('model') / 'tiny.safetensors', windows,
                                seed=0, rate=RATE)


@pytest.fixture(scope='module')
def network(checkpoint):
    return MotionPredictor.from_checkpoint(checkpoint)


def config(**solver):
    # wall_time is a safety net here, not a budget: rows are carried as under a
    # tight one (exact_min_budget None), unless a test says otherwise. Five
    # candidates after carried rows: with this tiny network's rows the carried
    # step then lowers the cost, so the tests count the rows' mechanics, not
    # the trials' luck (the default's 3 is measured on the shipped model).
    budget = {'max_iterations': 25, 'wall_time': 3.0, 'exact_min_budget': None,
              'carried_trial_steps': 5}
    budget.update(solver)
    return OptimizationConfig.default().with_solver(**budget)


def fill(online, motion, n, start=0, person='default', rate=RATE):
    for stamp, state in zip(stamps_at(n, rate, T0 + round(start * 1e9 / rate)),
                            motion[start:start + n]):
        assert online.add(int(stamp), state, person)


def test_ready_after_one_second_and_bounded_buffer(network, motion):
    online = OnlinePredictor(network)
    assert not online.ready()
    with pytest.raises(NotReadyError, match='no state'):
        online.step()
    fill(online, motion, 29)
    assert not online.ready()
    with pytest.raises(NotReadyError, match='30 frames'):
        online.step()
    fill(online, motion, 1, start=29)
    assert online.ready()
    fill(online, motion, 170, start=30)
    stats = online.stats()
    assert stats['accepted'] == stats['received'] == 200
    # A ring buffer: the 1 s the network reads plus the frames a late cycle may
    # still answer, not everything.
    from hmp_ros.online import CATCH_UP_FRAMES
    assert 30 <= stats['buffered'] <= 34 + CATCH_UP_FRAMES
    grid, history = online.history()
    np.testing.assert_array_equal(history, motion[170:200])
    np.testing.assert_allclose(grid, stamps_at(200)[170:200], atol=1)  # ns rounding


def test_duplicate_and_out_of_order_stamps_are_dropped_and_counted(network, motion):
    online = OnlinePredictor(network)
    stamps = stamps_at(40)
    for i in range(35):
        assert online.add(int(stamps[i]), motion[i])
    before = online.history()[1].copy()
    assert not online.add(int(stamps[34]), motion[100])        # duplicate stamp
    assert not online.add(int(stamps[20]), motion[101])        # older than the newest
    assert not online.add(int(stamps[34]) - 1, motion[102])    # 1 ns older
    stats = online.stats()
    assert (stats['duplicates'], stats['out_of_order'], stats['accepted']) == (1, 2, 35)
    np.testing.assert_array_equal(online.history()[1], before)
    assert online.last_stamp() == stamps[34]


def test_gap_restarts_the_history(network, motion):
    online = OnlinePredictor(network, max_gap=0.5)
    fill(online, motion, 40)
    assert online.ready()
    assert online.add(int(stamps_at(40)[-1] + 600_000_000), motion[40])  # 0.6 s later
    assert online.stats()['resets'] == 1
    assert not online.ready() and online.stats()['buffered'] == 1


def test_resampling_a_faster_stream_to_the_model_rate():
    truth = synthesize(3.0, seed=5, rate=90.0)          # ground truth at 90 Hz
    human = HumanModel.default()
    stamps90 = stamps_at(len(truth), 90.0)
    net_rate_grid = np.arange(len(truth))[::-3][:30][::-1]  # 30 Hz frames ending at the last one
    for step, tol_m in ((2, 0.01), (1, 1e-9)):      # 45 Hz input (interpolated) / 90 Hz (exact)
        idx = np.arange(len(truth))[::-step][::-1]     # samples that include the last frame
        out = resample_states(stamps90[idx], truth[idx], stamps90[net_rate_grid])
        err = np.linalg.norm(human.key_points(out) - human.key_points(truth[net_rate_grid]),
                             axis=-1)
        assert err.max() < tol_m, (step, err.max())
    # Interpolation is needed: the nearest 45 Hz sample would be clearly worse.
    idx = np.arange(len(truth))[::-2][::-1]
    nearest = idx[np.abs(idx[None, :] - net_rate_grid[:, None]).argmin(1)]
    near_err = np.linalg.norm(human.key_points(truth[nearest])
                              - human.key_points(truth[net_rate_grid]), axis=-1).max()
    interp = resample_states(stamps90[idx], truth[idx], stamps90[net_rate_grid])
    interp_err = np.linalg.norm(human.key_points(interp)
                                - human.key_points(truth[net_rate_grid]), axis=-1).max()
    assert interp_err < 0.5 * near_err


def test_slerp_halfway_between_two_rotations():
    a = np.zeros((2, STATE_DIM))
    a[1, 0] = 1.0                      # base x: 0 -> 1 m
    a[1, 3 + 3 * 5 + 2] = 1.2          # lShoulder RotZ: 0 -> 1.2 rad
    a[1, 5] = -3.0                     # base RotZ 0 -> -3 rad: the short way round
    out = resample_states(np.array([0, 100_000_000]), a, np.array([50_000_000]))[0]
    assert out[0] == pytest.approx(0.5)
    assert out[3 + 3 * 5 + 2] == pytest.approx(0.6)
    assert out[5] == pytest.approx(-1.5)


def test_online_stream_at_another_rate_becomes_ready_and_predicts(network):
    online = OnlinePredictor(network, horizon=10)
    motion60 = synthesize(2.0, seed=2, rate=60.0)
    stamps = stamps_at(len(motion60), 60.0)
    for i in range(58):
        online.add(int(stamps[i]), motion60[i])
    assert not online.ready()            # 57/60 s < 29/30 s
    online.add(int(stamps[58]), motion60[58])
    assert online.ready()
    grid, history = online.history()
    assert np.allclose(np.diff(grid), FRAME_NS, atol=1)
    np.testing.assert_allclose(history, motion60[58::-2][::-1][-30:], atol=1e-9)  # grid on samples
    assert online.step().states_urdf.shape == (10, STATE_DIM)


def test_prediction_shapes_stamps_and_values(network, motion):
    human = HumanModel.default()
    online = OnlinePredictor(network, human=human, horizon=45)
    fill(online, motion, 50)
    now = int(stamps_at(50)[-1]) + 20_000_000
    pred = online.step(now)
    assert pred.horizon == 45 and pred.states_urdf.shape == (45, STATE_DIM)
    assert pred.key_points.shape == (45, 9, 3)
    assert np.all(np.isfinite(pred.states_urdf)) and np.all(np.isfinite(pred.key_points))
    last = int(stamps_at(50)[-1])
    assert pred.last_stamp_ns == last and pred.age == pytest.approx(0.02)
    expected = last + np.round(np.arange(1, 46) * FRAME_NS).astype(np.int64)
    np.testing.assert_array_equal(pred.stamps_ns, expected)
    assert not pred.optimised and not pred.fell_back and pred.solve_time == 0.0
    assert pred.predict_time > 0 and pred.reason == 'optimisation off'
    # The network's own prediction of the same history, and its key points.
    direct = network.predict_urdf(motion[20:50], 45)
    np.testing.assert_allclose(human.key_points(pred.states_urdf), human.key_points(direct),
                               atol=1e-5)
    np.testing.assert_allclose(pred.key_points, human.key_points(pred.states_urdf), atol=1e-5)


def test_horizon_limits(network, motion):
    online = OnlinePredictor(network, horizon=MAX_HORIZON)
    fill(online, motion, 30)
    assert online.step().states_urdf.shape == (120, STATE_DIM)
    for bad in (0, 121, 2.5, True):
        with pytest.raises(ValueError, match='horizon'):
            OnlinePredictor(network, horizon=bad)
        with pytest.raises(ValueError, match='horizon'):
            online.set_horizon(bad)


def test_goal_optimisation_moves_the_key_point_and_warm_starts_next_cycle(network, motion):
    online = OnlinePredictor(network, horizon=30, config=config(), optimise=True)
    online.warm_up()
    fill(online, motion, 40)
    plain = online.step()
    assert not plain.optimised and plain.reason == 'no goal and no obstacles'
    goal = plain.key_points[-1, RWRIST] + np.array([0.25, -0.15, 0.2])
    online.set_goal(goal, 'rWrist')
    first = online.step()
    assert first.optimised and not first.fell_back and not first.warm_started
    before = np.linalg.norm(plain.key_points[-1, RWRIST] - goal)
    after = np.linalg.norm(first.key_points[-1, RWRIST] - goal)
    assert after < 0.3 * before, (before, after)
    assert first.solve_time > 0 and first.solver['iterations'] >= 1
    assert first.solver['cost_final'] < first.solver['cost_initial']
    # The optimisation bends, it does not jump: the first frame stays near the network's.
    assert np.linalg.norm(first.key_points[0] - plain.key_points[0], axis=-1).max() < 0.05

    # Next cycle, one frame later: seeded with the previous delta shifted by one step.
    fill(online, motion, 1, start=40)
    second = online.step()
    assert second.warm_started and second.warm_shift == 1 and second.optimised
    # The shifted solution starts far below delta = 0 (whose cost is the first cycle's start).
    assert second.solver['cost_initial'] < 0.25 * first.solver['cost_initial']
    assert np.linalg.norm(second.key_points[-1, RWRIST] - goal) < 0.3 * before

    # Three frames later (a 10 Hz cycle at a 30 Hz model): shifted by three.
    fill(online, motion, 3, start=41)
    assert online.step().warm_shift == 3

    online.set_goal(None)
    assert not online.step().optimised


def test_a_carried_model_that_fails_keeps_the_warm_start_and_is_dropped(network, motion):
    # No time for anything but the first trial: cycle 2 starts from cycle 1's goal
    # rows; made to point the wrong way, their step fails. The previous solution,
    # evaluated on the new frame, is published (not the network's prediction), and
    # the next cycle linearises afresh. With the paper's states off the limb: with
    # the network's own there (the default), this tiny network's first cycle lands
    # near enough to the goal that a wrong-way step can still win by shrinking delta.
    # carried_first_trial 'always': the carried trial is taken whatever the clock says.
    online = OnlinePredictor(network, horizon=30, optimise=True, config=config(
        wall_time=1e-6, cold_start='solve', carried_first_trial='always').replace(
            off_limb_states='optimised'))
    fill(online, motion, 40)
    plain = online.step()
    goal = plain.key_points[-1, RWRIST] + np.array([0.25, -0.15, 0.2])
    online.set_goal(goal, 'rWrist')
    first = online.step()
    assert first.optimised and first.solver['iterations'] == 1
    track = online._tracks['default']
    assert track.warm.goal_rows is not None
    track.warm.goal_rows = -track.warm.goal_rows
    fill(online, motion, 1, start=40)
    second = online.step()
    assert second.optimised and second.warm_started and second.solver['iterations'] == 0
    assert second.reason.startswith('warm start kept')
    network_error = np.linalg.norm(second.network_states_urdf[-1] - second.states_urdf[-1])
    assert network_error > 1e-3          # not the network's own prediction
    assert second.goal_error < np.linalg.norm(plain.key_points[-1, RWRIST] - goal)
    assert track.warm.goal_rows is None


def test_a_carried_trial_waits_for_the_budget(network, motion):
    """carried_first_trial 'within_budget': with no time for a trial
    after the carried start point, the cycle publishes that start point (the
    previous solution on the new frame), takes no step and no backward pass, and
    keeps the rows for the next cycle, one cycle older; with time, it steps."""
    def cycles(wall_time):
        online = OnlinePredictor(network, horizon=30, optimise=True, config=config(
            wall_time=wall_time, cold_start='solve', carried_first_trial='within_budget'
        ).replace(off_limb_states='optimised'))
        fill(online, motion, 40)
        plain = online.step()
        online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.25, -0.15, 0.2]), 'rWrist')
        first = online.step()
        track = online._tracks['default']
        rows, age = track.warm.goal_rows.clone(), track.warm.goal_rows_age
        fill(online, motion, 1, start=40)
        return first, online.step(), track, rows, age

    first, second, track, rows, age = cycles(1e-6)
    assert first.optimised and first.solver['iterations'] == 1     # a cold solve still steps
    assert second.optimised and second.warm_started
    assert second.solver['iterations'] == 0 and second.solver['linearisations'] == 0
    assert second.solver['status'] == 'time_budget' and second.reason.startswith('warm start kept')
    assert np.linalg.norm(second.network_states_urdf[-1] - second.states_urdf[-1]) > 1e-3
    assert track.warm.goal_rows is not None and track.warm.goal_rows_age == age + 1
    # Carried on as they were (by lag, an unchanged horizon keeps every row's place).
    torch.testing.assert_close(track.warm.goal_rows, rows.to(track.warm.goal_rows.dtype))

    _, stepped, _, _, _ = cycles(10.0)
    assert stepped.solver['iterations'] >= 1
    assert stepped.solver['cost_final'] < second.solver['cost_final']


def test_solver_fallback_keeps_the_unoptimised_prediction(network, motion):
    # A key point deep inside an obstacle with a huge alpha: exp(-alpha SDF) overflows,
    # the solver's guard falls back to delta = 0.
    cfg = config().replace(alpha=1.0e4)
    online = OnlinePredictor(network, config=cfg, optimise=True)
    fill(online, motion, 30)
    plain = online.step()
    pelvis = plain.key_points[0, KEY_POINT_INDEX['pelvis']]
    online.set_scene(Scene([Sphere(pelvis, 0.5)]))
    pred = online.step()
    assert pred.fell_back and not pred.optimised
    assert 'fell back' in pred.reason and pred.solver['fell_back']
    np.testing.assert_allclose(pred.states_urdf, plain.states_urdf, atol=1e-9)
    online.set_scene(None)
    assert online.step().reason == 'no goal and no obstacles'


def test_people_are_tracked_apart(network, motion):
    online = OnlinePredictor(network, horizon=5)
    fill(online, motion, 30, person='alice')
    fill(online, motion, 10, start=100, person='bob')
    assert online.ready('alice') and not online.ready('bob') and not online.ready()
    assert sorted(online.people()) == ['alice', 'bob']
    assert online.step(person='alice').person == 'alice'
    with pytest.raises(NotReadyError):
        online.step(person='bob')
    assert online.stats('bob')['accepted'] == 10 and online.stats()['accepted'] == 40
    online.reset('alice')
    assert not online.ready('alice')


def test_bad_input_is_rejected(network, motion):
    online = OnlinePredictor(network)
    with pytest.raises(ValueError, match='66'):
        online.add(T0, motion[0, :65])
    bad = motion[0].copy()
    bad[10] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        online.add(T0, bad)
    with pytest.raises(ValueError, match='integer nanoseconds'):
        online.add(1.5e9, motion[0])
    with pytest.raises(ValueError, match='person'):
        online.add(T0, motion[0], person='')
    assert online.stats()['accepted'] == 0 and online.last_stamp() is None
    with pytest.raises(ValueError, match='key point'):
        OnlinePredictor(network, goal_key_point='nose')
    with pytest.raises(ValueError, match='goal'):
        online.set_goal([1.0, 2.0])
    with pytest.raises(ValueError, match='goal'):
        online.set_goal([1.0, np.inf, 0.0])
    with pytest.raises(ValueError, match='max_gap'):
        OnlinePredictor(network, max_gap=0.01)
    with pytest.raises(TypeError):
        OnlinePredictor('models/none.safetensors')


def test_batched_predictions_equal_single_ones(network, motion):
    """predict_people / predict_many give each person's own step() prediction."""
    online = OnlinePredictor(network, horizon=10)
    for person, offset in (('a', 0), ('b', 20), ('c', 45)):
        for i in range(offset, offset + 40):
            online.add(T0 + round(i * FRAME_NS), motion[i], person=person)
    together = {p.person: p for p in online.predict_people()}
    assert set(together) == {'a', 'b', 'c'}
    for person in ('a', 'b', 'c'):
        alone = online.step(person=person)
        assert together[person].last_stamp_ns == alone.last_stamp_ns
        np.testing.assert_allclose(together[person].states_urdf, alone.states_urdf, atol=1e-5)
    # the two frames before b's newest, answered late, in one pass
    newest = online.last_stamp('b')
    late = online.predict_many([newest - 2 * round(FRAME_NS), newest - round(FRAME_NS)], person='b')
    assert [p.last_stamp_ns for p in late] == [newest - 2 * round(FRAME_NS), newest - round(FRAME_NS)]


def test_spaced_stamps_keep_one_frame_per_prediction_period():
    from hmp_ros.online import spaced_stamps
    ms = 1_000_000
    stamps = [k * 33 * ms for k in range(1, 12)]          # a 30 Hz stream after stamp 0
    # rate 10 Hz: one owed frame per 100 ms (less 10 % slack), none within 90 ms of the newest.
    assert spaced_stamps(stamps, 0, 12 * 33 * ms, 100 * ms) == [99 * ms, 198 * ms, 297 * ms]
    # rate 30 Hz: every frame is owed.
    assert spaced_stamps(stamps, 0, 12 * 33 * ms, 33 * ms) == stamps
    # nothing answered before: the first pending frame counts.
    assert spaced_stamps(stamps[:4], None, 5 * 33 * ms, 100 * ms) == [33 * ms]
    assert spaced_stamps([], 0, None, 100 * ms) == []


def test_late_stamps_follow_the_buffer(network, motion):
    online = OnlinePredictor(network)
    fill(online, motion, 40)
    newest = online.last_stamp()
    answered = online.pending_stamps(None)[0]
    every = online.late_stamps(answered, round(FRAME_NS))
    assert every == [s for s in online.pending_stamps(answered) if s != newest]
    sparse = online.late_stamps(answered, round(3 * FRAME_NS))
    assert sparse and set(sparse) < set(every)
    assert all(b - a >= 0.9 * 3 * FRAME_NS for a, b in zip([answered] + sparse, sparse))


def test_the_config_sets_how_delta_passes_the_velocity_skip(network):
    config = OptimizationConfig.default()
    assert config.delta_mode == 'acceleration'
    OnlinePredictor(network, config=config.replace(delta_mode='velocity'))
    assert network.network.delta_persists is False and network.decoder.delta_persists is False
    OnlinePredictor(network, config=config)
    assert network.network.delta_persists is True and network.decoder.delta_persists is True
    with pytest.raises(ValueError, match='delta mode'):
        network.use_delta_mode('jerk')


def _solved_then_late(network, motion, cfg):
    """A predictor with one plain and one solved goal cycle, two frames fed after
    it: (predictor, the solved prediction, the first stamp owed an answer)."""
    online = OnlinePredictor(network, horizon=30, config=cfg, optimise=True)
    fill(online, motion, 40)
    plain = online.step()
    online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.2, 0.0, 0.1]), 'rWrist')
    solved = online.step()
    assert solved.optimised
    fill(online, motion, 2, start=40)
    return online, solved, online.pending_stamps(solved.last_stamp_ns)[0]


def test_late_frames_with_the_newest_delta_in_one_pass(network, motion):
    """A frame answered late carries the newest solve's δ (shifted) and the plain
    network beside it; both come from one batched pass and equal separate ones."""
    online, solved, late_stamp = _solved_then_late(network, motion, config())
    (late,) = online.predict_many([late_stamp])
    assert late.reason.startswith('the newest solve')
    history = state_layout.urdf_to_expmap(online.history_at(late_stamp), time_axis=0)
    delta = torch.as_tensor(online._late_delta('default', late_stamp, 30))
    with torch.no_grad():
        alone = network.predict(history, 30, delta).double().numpy()
    plain_alone = network.predict(history, 30).double().numpy()
    track = online._tracks['default']     # the solve's blend (off_limb_states, standing_lower_body)
    blended = alone if track.state_mask is None else blend_states(
        torch.as_tensor(alone), torch.as_tensor(plain_alone), track.state_mask,
        track.state_hold).numpy()
    np.testing.assert_allclose(state_layout.urdf_to_expmap(late.states_urdf, time_axis=0),
                               blended, atol=1e-5)
    np.testing.assert_allclose(state_layout.urdf_to_expmap(late.network_states_urdf, time_axis=0),
                               plain_alone, atol=1e-5)
    assert np.abs(alone - plain_alone).max() > 1e-4     # the δ is not zero


@pytest.mark.parametrize('alignment', ['lag', 'time'])
def test_late_and_next_cycles_take_the_solved_delta_by_the_configured_alignment(
        network, motion, alignment):
    """solver.warm_start_alignment: 'lag' keeps the solved delta at its steps to the
    horizon's end (the same delta, same horizon); 'time' shifts it by the frames
    since, zero-padded at the end."""
    online, solved, late_stamp = _solved_then_late(
        network, motion, config(warm_start_alignment=alignment))
    shift = round((late_stamp - solved.last_stamp_ns) / FRAME_NS)
    assert shift >= 1
    track = online._tracks['default']
    solution = track.warm._previous['delta'].double().numpy()
    late = online._late_delta('default', late_stamp, 30)
    expected = solution if alignment == 'lag' else \
        np.concatenate((solution[shift:], np.zeros((shift, solution.shape[1]))))
    np.testing.assert_allclose(late, expected)
    assert np.abs(solution).max() > 1e-4
    # the next cycle starts from the same
    track.warm.shift = shift
    start = track.warm.initial(30, alignment=alignment)['delta'].double().numpy()
    np.testing.assert_allclose(start, expected)


def _late_pair(network, motion, optimise):
    """Two predictors fed alike (one plain and one solved cycle when ``optimise``),
    three frames on; the two frames before the newest are owed."""
    pair = []
    for _ in range(2):
        online = OnlinePredictor(network, horizon=30, config=config(), optimise=optimise,
                                 late_answer_mode='own_history')
        fill(online, motion, 40)
        if optimise:
            plain = online.step()
            online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.2, 0.0, 0.1]), 'rWrist')
            assert online.step().optimised
        fill(online, motion, 3, start=40)
        pair.append(online)
    newest = pair[0].last_stamp()
    return pair, [newest - 2 * round(FRAME_NS), newest - round(FRAME_NS)]


@pytest.mark.parametrize('optimise', [False, True])
def test_late_frames_ride_in_the_cycle_passes(network, motion, optimise):
    """step_with_late answers the owed frames as predict_many before step() would
    (the newest solve's delta, and the plain network beside it), from the cycle's
    own passes (their predict_time is the cycle's), and the cycle's own prediction
    is step()'s."""
    (a, b), late = _late_pair(network, motion, optimise)
    expected = a.predict_many(late)
    alone = a.step()
    prediction, answers = b.step_with_late(None, late)
    assert [p.last_stamp_ns for p in answers] == late
    # float32 rounding of the larger batch, through a solve's iterations: 2e-3
    # (1.1e-3 measured with off_limb_control 1000, 2e-5 with the paper's plain
    # ||delta||^2 and states; 1 mrad is 1 mm at 1 m)
    np.testing.assert_allclose(prediction.states_urdf, alone.states_urdf, atol=2e-3)
    assert prediction.optimised == alone.optimised == optimise
    for got, want in zip(answers, expected):
        assert got.reason == want.reason
        assert got.predict_time == prediction.predict_time
        np.testing.assert_allclose(got.states_urdf, want.states_urdf, atol=1e-5)
        np.testing.assert_allclose(got.network_states_urdf, want.network_states_urdf, atol=1e-5)
    if optimise:
        assert answers[0].reason.startswith('the newest solve')
        assert np.abs(answers[0].states_urdf - answers[0].network_states_urdf).max() > 1e-4
    # Bent by the carried delta, not solved: flagged so that the node publishes the
    # network's prediction beside it.
    assert [p.delta_carried for p in answers] == [optimise] * len(answers)
    assert not any(p.optimised for p in answers)
    # nothing owed: the same as step()
    assert b.step_with_late(None, [])[1] == []


def _standing_goal_cycle_and_late_answer(network, motion, cfg):
    """A person standing, a right-wrist goal well within reach (fully gated): the
    predictor, its goal cycle and the late answer carrying that cycle's delta."""
    still = np.repeat(motion[40:41], 80, axis=0)
    online = OnlinePredictor(network, horizon=30, optimise=True, config=cfg,
                             late_answer_mode='own_history')
    fill(online, still, 40)
    plain = online.step()
    wrist, pelvis = plain.key_points[-1, RWRIST], plain.key_points[-1, KEY_POINT_INDEX['pelvis']]
    goal = wrist + np.array([0.0, 0.0, 0.15])
    goal[:2] += 0.5 * (pelvis[:2] - wrist[:2])
    online.set_goal(goal, 'rWrist')
    cycle = online.step()
    assert cycle.optimised
    fill(online, still, 3, start=40)
    _, answers = online.step_with_late(None, [online.last_stamp() - 2 * round(FRAME_NS)])
    assert answers[0].reason.startswith('the newest solve')
    return online, cycle, answers[0]


def test_late_answers_keep_the_networks_states_off_the_limb_as_the_cycle_does(network, motion):
    """A standing person's hand goal (off_limb_states 'network'): the cycle's
    prediction off the wrist's limb is the network's own, and so is every late
    answer carrying that cycle's delta; with the paper's states both move."""
    from hmp_ros.skeleton import JOINT_NAMES, limb_of, rotation_slice
    from hmp_ros.state import urdf_to_expmap

    on = np.zeros(66, dtype=bool)
    for joint in limb_of('rWrist'):
        on[rotation_slice(JOINT_NAMES.index(joint) + 1)] = True
    moved = {}
    for states in ('network', 'optimised'):
        online, cycle, answer = _standing_goal_cycle_and_late_answer(
            network, motion, config().replace(off_limb_states=states, standing_lower_body='network'))
        mask = online._tracks['default'].state_mask
        assert (mask is None) == (states == 'optimised')
        assert mask is None or float(mask.min()) == 0.0
        offs = []
        for p in (cycle, answer):
            got = urdf_to_expmap(p.states_urdf, time_axis=0)
            own = urdf_to_expmap(p.network_states_urdf, time_axis=0)
            offs.append(float(np.abs(got[:, ~on] - own[:, ~on]).max()))
            assert float(np.abs(got[:, on] - own[:, on]).max()) > 1e-4   # the limb moved
        moved[states] = max(offs)
    assert moved['network'] < 1e-5 < 1e-4 < moved['optimised']


def test_late_answers_hold_the_lower_body_as_the_cycle_does(network, motion):
    """standing_lower_body 'held': in the cycle and in the late answer the base and
    legs stay at their own network prediction's first frame."""
    from hmp_ros.skeleton import JOINT_NAMES, rotation_slice
    from hmp_ros.state import urdf_to_expmap

    lower = np.zeros(66, dtype=bool)
    lower[:6] = True
    for joint in ('lHip', 'lKnee', 'lAnkle', 'lToe', 'rHip', 'rKnee', 'rAnkle', 'rToe'):
        lower[rotation_slice(JOINT_NAMES.index(joint) + 1)] = True
    online, cycle, answer = _standing_goal_cycle_and_late_answer(
        network, motion, config().replace(standing_lower_body='held'))
    assert online._tracks['default'].state_hold is not None
    moves = []
    for p in (cycle, answer):
        got = urdf_to_expmap(p.states_urdf, time_axis=0)
        own = urdf_to_expmap(p.network_states_urdf, time_axis=0)
        np.testing.assert_allclose(got[:, lower], np.repeat(own[:1, lower], 30, axis=0), atol=1e-6)
        moves.append(float(np.abs(own[:, lower] - own[:1, lower]).max()))
    assert max(moves) > 1e-3       # the network's own lower body moves: the hold shows


def test_late_frames_get_a_pass_of_their_own_when_the_solve_makes_none(network, motion):
    """L-BFGS does not carry companion rows: the owed frames are answered as
    predict_many answers them, in a pass of their own."""
    (a, b), late = _late_pair(network, motion, True)
    for online in (a, b):
        online.config = online.config.with_solver(method='lbfgs')
    expected = a.predict_many(late)
    prediction, answers = b.step_with_late(None, late)
    assert prediction.optimised
    for got, want in zip(answers, expected):
        np.testing.assert_allclose(got.states_urdf, want.states_urdf, atol=1e-5)
        assert got.predict_time != prediction.predict_time


def test_late_frames_are_continued_from_the_cycles_prediction_by_default(network, motion):
    """late_answer_mode 'continued' (the default): an owed frame m frames behind
    the cycle gets the cycle's first T - m frames, its first point m + 1 frames
    after it, and the cycle's own passes carry nothing for it (its prediction is
    step()'s to the bit)."""
    (a, b), late = _late_pair(network, motion, True)
    for online in (a, b):
        online.late_answer_mode = 'continued'
    alone = a.step()
    prediction, answers = b.step_with_late(None, late)
    np.testing.assert_array_equal(prediction.states_urdf, alone.states_urdf)
    assert prediction.optimised
    goal = b.goal()
    assert [p.last_stamp_ns for p in answers] == late
    for answer in answers:
        behind = round((prediction.last_stamp_ns - answer.last_stamp_ns) / FRAME_NS)
        keep = 30 - behind
        assert behind in (1, 2) and answer.horizon == keep
        assert answer.continued_from_ns == prediction.last_stamp_ns
        np.testing.assert_array_equal(answer.stamps_ns, prediction.stamps_ns[:keep])
        np.testing.assert_array_equal(answer.states_urdf, prediction.states_urdf[:keep])
        np.testing.assert_array_equal(answer.key_points, prediction.key_points[:keep])
        np.testing.assert_array_equal(answer.network_states_urdf,
                                      prediction.network_states_urdf[:keep])
        assert abs(answer.time_from_start_ns[0] - (behind + 1) * FRAME_NS) < 1e3
        assert answer.optimised and answer.predict_time == 0.0
        assert answer.goal_error == pytest.approx(
            np.linalg.norm(prediction.key_points[keep - 1, RWRIST] - goal))
    # The own-history answers of the same frames are other predictions.
    b.late_answer_mode = 'own_history'
    _, own = b.step_with_late(None, late)
    assert all(p.continued_from_ns is None for p in own)
    assert np.abs(own[0].key_points[-1] - answers[0].key_points[-1]).max() > 1e-4


def test_late_frames_a_horizon_behind_get_their_own_history(network, motion):
    """A frame as far behind as the horizon has none of the cycle's frames in its
    horizon: it is answered from its own history, the nearer one is continued."""
    online = OnlinePredictor(network, horizon=2)
    fill(online, motion, 45)
    newest = online.last_stamp()
    late = [newest - 2 * round(FRAME_NS), newest - round(FRAME_NS)]
    (own,) = online.predict_many(late[:1])
    prediction, answers = online.step_with_late(None, late)
    assert [p.last_stamp_ns for p in answers] == late
    assert answers[0].continued_from_ns is None and answers[0].horizon == 2
    np.testing.assert_allclose(answers[0].states_urdf, own.states_urdf, atol=1e-5)
    assert answers[1].continued_from_ns == newest and answers[1].horizon == 1
    np.testing.assert_array_equal(answers[1].states_urdf, prediction.states_urdf[:1])
    with pytest.raises(ValueError, match='late answer mode'):
        OnlinePredictor(network, late_answer_mode='newest')


def test_the_preparation_phase_spares_the_next_cycle_its_linearisation(network, motion):
    """Carried goal rows are refreshed by a linearisation every carried_cycles
    cycles; prepare(), run after a cycle is out, refreshes them beforehand, so
    the next cycle takes its step from them instead of a backward pass."""
    def run(prepare):
        cfg = config(max_iterations=1, secant_steps=0, carried_cycles=1)
        online = OnlinePredictor(network, horizon=30, config=cfg, optimise=True)
        fill(online, motion, 40)
        plain = online.step()
        online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.1, -0.05, 0.1]), 'rWrist')
        counts = [online.step().solver['linearisations']]      # no rows yet: linearises
        assert not online.preparation_due()                       # its rows are fresh
        for k in range(3):
            fill(online, motion, 1, start=40 + k)
            if prepare and online.preparation_due():
                assert online.prepare()
                assert not online.preparation_due()
            cycle = online.step()
            assert cycle.optimised and cycle.warm_started
            counts.append(cycle.solver['linearisations'])
        return counts

    # carried_cycles 1: every second cycle refreshes its rows in-cycle ...
    assert run(prepare=False) == [1, 0, 1, 0]
    # ... unless the preparation phase did it between the cycles.
    assert run(prepare=True) == [1, 0, 0, 0]


def test_a_budget_that_holds_a_linearisation_linearises_every_cycle(network, motion):
    """With wall_time at least solver.exact_min_budget every goal cycle takes the
    exact step (a backward pass) and no rows are carried, so there is nothing to
    prepare; below it the same cycles carry rows."""
    def run(exact_min_budget):
        cfg = config(max_iterations=1, secant_steps=0, exact_min_budget=exact_min_budget)
        online = OnlinePredictor(network, horizon=30, config=cfg, optimise=True)
        fill(online, motion, 40)
        plain = online.step()
        online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.1, -0.05, 0.1]), 'rWrist')
        counts = []
        for k in range(3):
            if k:
                fill(online, motion, 1, start=39 + k)
            cycle = online.step()
            assert cycle.optimised
            counts.append(cycle.solver['linearisations'])
            assert not online.preparation_due()
        return counts

    assert run(exact_min_budget=1.0) == [1, 1, 1]      # 3 s a solve holds one
    assert run(exact_min_budget=10.0) == [1, 0, 0]


def _first_goal_cycles(network, motion, cycles, **solver):
    """A person's first ``cycles`` goal cycles (the preparation phase after each):
    (the plain prediction before the goal, the cycles, preparations run)."""
    # The lower body from the network: these tests are of the cold start's
    # mechanism, and their thresholds were set on that problem (with the lower
    # body held one carried step gets the goal from 15 to 11 cm here, not to 7).
    cfg = config(max_iterations=1, **solver).replace(standing_lower_body='network')
    online = OnlinePredictor(network, horizon=30, config=cfg, optimise=True)
    fill(online, motion, 40)
    plain = online.step()
    online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.1, -0.05, 0.1]), 'rWrist')
    out, prepared = [], []
    for k in range(cycles):
        if k:
            fill(online, motion, 1, start=39 + k)
        out.append(online.step())
        prepared.append(online.prepare())
    return online, plain, out, prepared


def test_a_deferred_cold_start_publishes_the_network_and_prepares_the_next_cycle(network, motion):
    """cold_start 'defer': a first goal cycle (no warm start, no rows to carry)
    publishes the network's own prediction, not optimised, and its linearisation
    runs in the preparation phase; the next cycle steps from those rows."""
    online, plain, (first, second, third), prepared = _first_goal_cycles(
        network, motion, 3, cold_start='defer')
    assert not first.optimised and not first.fell_back and 'deferred' in first.reason
    assert first.solver['status'] == 'deferred' and first.solver['linearisations'] == 0
    np.testing.assert_allclose(first.states_urdf, first.network_states_urdf, atol=1e-9)
    np.testing.assert_allclose(first.states_urdf, plain.states_urdf, atol=1e-5)   # one frame apart
    # The cost reported is that of what was published (delta = 0).
    assert first.solver['cost_final'] == first.solver['cost_initial'] > 0
    # The preparation took the solve's first step too: a delta and fresh rows.
    assert prepared[0]
    assert second.optimised and second.warm_started
    assert second.solver['linearisations'] == 0 and second.solver['iterations'] == 1
    assert second.goal_error < 0.5 * first.goal_error, (first.goal_error, second.goal_error)
    assert third.optimised and third.goal_error < first.goal_error


def test_a_deferred_cold_start_costs_the_next_cycle_no_convergence(network, motion):
    """The preparation after a deferred cold start takes the first iteration the
    cycle would have taken with 'solve' (on the same history), so the cycle after
    it publishes the same prediction as 'solve''s second cycle."""
    _, _, (solved_first, solved), _ = _first_goal_cycles(network, motion, 2, cold_start='solve')
    online, _, (deferred_first, deferred), prepared = _first_goal_cycles(
        network, motion, 2, cold_start='defer')
    assert solved_first.optimised and solved_first.solver['linearisations'] == 1
    assert deferred_first.solver['status'] == 'deferred' and prepared[0]
    assert deferred.optimised and deferred.solver['linearisations'] == 0
    assert online._tracks['default'].deferred_stamp is None
    assert not online.preparation_steps()      # the next preparation only linearises
    np.testing.assert_allclose(deferred.states_urdf, solved.states_urdf, atol=1e-4)
    assert deferred.goal_error == pytest.approx(solved.goal_error, abs=1e-4)
    assert deferred.goal_error < 0.5 * deferred_first.goal_error


def test_preparation_steps_tells_a_deferred_preparation(network, motion):
    """preparation_steps: True only for the preparation due after a deferred
    cold start (the node times those apart from plain ones)."""
    cfg = config(max_iterations=1, cold_start='defer').replace(standing_lower_body='network')
    online = OnlinePredictor(network, horizon=30, config=cfg, optimise=True)
    fill(online, motion, 40)
    assert not online.preparation_steps() and not online.preparation_steps('nobody')
    plain = online.step()
    online.set_goal(plain.key_points[-1, RWRIST] + np.array([0.1, -0.05, 0.1]), 'rWrist')
    assert online.step().solver['status'] == 'deferred'
    assert online.preparation_due() and online.preparation_steps()
    assert online.prepare()
    assert not online.preparation_steps()


def test_cold_start_solve_and_auto(network, motion):
    """'solve' linearises in the first cycle; 'auto' does so when the budget
    allows 1.4 linearisations (none measured yet: the 30 ms estimate), and
    defers when it does not."""
    _, _, (first,), _ = _first_goal_cycles(network, motion, 1, cold_start='solve', wall_time=1e-6)
    assert first.optimised and first.solver['linearisations'] == 1
    _, _, (first,), _ = _first_goal_cycles(network, motion, 1, cold_start='auto', wall_time=3.0)
    assert first.optimised and first.solver['linearisations'] == 1
    _, _, (first,), _ = _first_goal_cycles(network, motion, 1, cold_start='auto', wall_time=None)
    assert first.optimised
    online, _, (first,), _ = _first_goal_cycles(network, motion, 1, cold_start='auto',
                                                wall_time=0.02)
    assert first.solver['status'] == 'deferred'
    # With a measured linearisation inside the budget, a new person's cold start solves.
    online.linearisation_time = 0.001
    fill(online, motion, 40, person='other')
    online.set_goal(first.key_points[-1, RWRIST], 'rWrist', person='other')
    assert online.step(person='other').solver['linearisations'] == 1


def test_cold_start_is_validated():
    from hmp_ros.optim.config import ConfigError
    with pytest.raises(ConfigError, match='cold_start'):
        OptimizationConfig.from_dict({'solver': {'cold_start': 'later'}})
    with pytest.raises(ConfigError, match='carried_first_trial'):
        OptimizationConfig.from_dict({'solver': {'carried_first_trial': 'sometimes'}})
    assert OptimizationConfig.from_dict(
        {'solver': {'carried_first_trial': 'always'}}).solver.carried_first_trial == 'always'


def test_a_deferred_cold_start_answers_late_frames_in_its_rollout(network, motion):
    """A deferred first goal cycle owed earlier frames: their answers ride in its
    one rollout (the cycle's predict_time) and equal predict_many's."""
    pair = []
    for _ in range(2):
        online = OnlinePredictor(network, horizon=30, config=config(cold_start='defer'),
                                 optimise=True, late_answer_mode='own_history')
        fill(online, motion, 43)
        online.set_goal(np.array([0.5, -0.3, 1.2]), 'rWrist')
        pair.append(online)
    a, b = pair
    newest = a.last_stamp()
    late = [newest - 2 * round(FRAME_NS), newest - round(FRAME_NS)]
    expected = a.predict_many(late)
    prediction, answers = b.step_with_late(None, late)
    assert prediction.solver['status'] == 'deferred' and not prediction.optimised
    assert [p.last_stamp_ns for p in answers] == late
    for got, want in zip(answers, expected):
        np.testing.assert_allclose(got.states_urdf, want.states_urdf, atol=1e-5)
        assert got.reason == want.reason
        assert got.predict_time == prediction.predict_time     # no pass of their own
    # The deferred cycle's own prediction is the network's, as a cycle without a goal gives.
    b.set_goal(None)
    np.testing.assert_allclose(b.step().states_urdf, prediction.states_urdf, atol=1e-5)
