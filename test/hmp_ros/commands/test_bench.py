"""``hmp bench`` on a tiny configuration, with the shipped model, bags and solvers."""

import contextlib
import io
import json
import os

import numpy as np
import pytest
import torch

import shared_data
from hmp_ros.bench import CompetingProcess, _clips, _paper_predictor
from hmp_ros.bench import cycles as bench_cycles
from hmp_ros.bench.load import cpu_seconds
from hmp_ros.bench.data import reaching_clips, shipped_clips
from hmp_ros.bench.limits import rollout_flops, step_weights
from hmp_ros.bench.report import TARGETS, targets
from hmp_ros.cli import build_parser, main
from hmp_ros.commands import bench as bench_command
from hmp_ros.evaluation.methods import default_model_path
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.optim.config import OptimizationConfig
from hmp_ros.skeleton import KEY_POINT_INDEX

REQUIRED = {
    'device': None, 'threads': None,
    'predict': {'1': {'p50', 'p95'}, '4': {'p50', 'p95'}, '8': {'p50', 'p95'}},
    'goal_cycle': {'p50', 'p95', 'goal_error_m_median', 'cost_ratio'},
    'joint_cycle': {'p50', 'p95', 'collisions', 'cost_ratio'},
    'reference': {'goal_ms', 'joint_ms'},
    'speedup': {'goal', 'joint'},
    'loaded': {'goal_cycle': {'p50', 'p95'}},
    'limit_fraction': None,
}


@pytest.fixture(scope='module')
def predictor():
    return MotionPredictor.from_checkpoint(default_model_path())


@pytest.fixture(scope='module')
def quick(tmp_path_factory):
    """One ``hmp bench --quick`` run: (exit code, report, stdout, stderr, out dir)."""
    out = tmp_path_factory.mktemp('bench')
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(['bench', '--out', str(out), '--quick'])
    report = json.loads((out / 'bench.json').read_text()) if code == 0 else None
    return code, report, stdout.getvalue(), stderr.getvalue(), out


def _pair_ok(d):
    assert d['p50'] > 0 and d['p95'] >= d['p50'], d


def test_quick_run_writes_the_issue_schema(quick):
    code, report, stdout, stderr, out = quick
    assert code == 0, stderr
    for key, sub in REQUIRED.items():
        assert key in report, key
        if isinstance(sub, set):
            assert set(report[key]) == sub, key
        elif isinstance(sub, dict):
            assert set(report[key]) == set(sub), key
            for inner, fields in sub.items():
                assert set(report[key][inner]) == fields, (key, inner)
    assert report['device'] == 'cpu' and report['threads'] == 1
    assert isinstance(report['notes'], list) and len(report['notes']) >= 8
    # Strict JSON: no NaN or infinity anywhere.
    json.loads((out / 'bench.json').read_text(), parse_constant=lambda c: pytest.fail(c))
    assert (out / 'bench.txt').read_text().strip() in stdout
    assert '[bench]' in stderr and 'reference goal' in stderr


def test_quick_run_figures_are_consistent(quick):
    _, report, _, _, _ = quick
    d = report['details']
    counts = d['counts']
    for people in ('1', '4', '8'):
        _pair_ok(report['predict'][people])
        assert counts[f'predict_{people}'] >= 4
    # Eight people in one batched pass cost less than stepping them one after the other.
    assert report['predict']['8']['p50'] < d['predict_sequential_ms']['8']['p50']
    assert report['predict']['8']['p50'] > report['predict']['1']['p50']
    goal = report['goal_cycle']
    _pair_ok(goal)
    assert goal['p50'] >= d['goal_solve_ms']['p50'] > 0          # predict + solve >= solve
    assert 0 <= goal['goal_error_m_median'] < 0.5
    # The optimised prediction is closer to the goal than the network's own.
    assert goal['goal_error_m_median'] < d['goal_network_error_m_median']
    assert counts['goal_cycles'] >= 4 and counts['goal_references'] >= 1
    pairs = d['cost_pairs']['goal']
    assert len(pairs) == counts['goal_references']
    assert goal['cost_ratio'] == pytest.approx(np.median([a / b for a, b in pairs]))
    assert report['speedup']['goal'] == pytest.approx(
        report['reference']['goal_ms'] / d['goal_solve_ms']['p50'])
    # The rebuilt problems are the online ones: the same network prediction.
    assert d['reference_goal']['network_mismatch_max'] < 1e-5
    assert d['reference_joint']['network_mismatch_max'] < 1e-5

    joint = report['joint_cycle']
    _pair_ok(joint)
    assert isinstance(joint['collisions'], int) and joint['collisions'] >= 0
    assert counts['joint_cycles'] >= 10 and counts['joint_references'] >= 1
    assert joint['cost_ratio'] > 0 and report['reference']['joint_ms'] > 0
    assert report['speedup']['joint'] == pytest.approx(
        report['reference']['joint_ms'] / d['joint_solve_ms']['p50'])
    # The plans hold the person (the robot yields), and so do their references; the
    # joint problem with the person free is solved beside them, for the same plans.
    assert d['reference_joint']['person_held'] == counts['joint_references']
    held = d['cost_pairs']['joint']
    free = d['cost_pairs']['joint_person_free']
    assert [a for a, _ in free] == [a for a, _ in held]
    assert all(b > 0 for _, b in free) and d['reference_joint_person_free']['cost_ratio'] > 0

    _pair_ok(report['loaded']['goal_cycle'])
    assert counts['loaded_cycles'] == counts['goal_cycles']
    assert d['loaded_p95_ratio'] == pytest.approx(
        report['loaded']['goal_cycle']['p95'] / goal['p95'])

    lim = d['limit']
    assert report['limit_fraction'] == pytest.approx(lim['achieved_gflops'] / lim['measured_gflops'])
    assert 0 < report['limit_fraction'] < 1.5
    assert lim['measured_gflops_batch8'] > lim['measured_gflops']   # batching reuses the weights

    paper = report['paper_size']
    assert paper['device'] == 'cpu' and paper['network'] == '3 x 1000'
    _pair_ok(paper['predict'])
    # 3 x 1000 has ~17x the weights of 3 x 256: its predict cycle is slower.
    assert paper['predict']['p50'] > report['predict']['1']['p50']


def test_quick_run_targets_and_notes(quick):
    _, report, stdout, _, _ = quick
    rows = {t['key']: t for t in report['targets']}
    assert set(rows) == {key for key, *_ in TARGETS}
    assert rows['goal_p95']['value'] == pytest.approx(report['goal_cycle']['p95'])
    assert rows['goal_p95']['passed'] == (report['goal_cycle']['p95'] <= 33)
    assert rows['predict8_p95']['passed'] == (report['predict']['8']['p95'] <= 100)
    assert rows['joint_collisions']['passed'] == (report['joint_cycle']['collisions'] == 0)
    assert rows['speedup_goal']['passed'] == (report['speedup']['goal'] >= 10)
    for t in report['targets']:
        assert ('PASS' if t['passed'] else 'FAIL') in stdout
    notes = ' '.join(report['notes'])
    assert 'ONE competing CPU-bound process' in notes and 'alternate clip by clip' in notes
    assert '--quick' in notes
    if report['details']['data'].startswith('shipped'):
        assert '1 s (30 frames) ahead' in notes
    else:
        assert 'reaching windows' in notes


def test_competing_processes_ran_through_the_loaded_clips_and_are_gone(quick):
    _, report, _, _, _ = quick
    d = report['details']
    assert d['competing_processes'] == d['counts']['goal_clips'] == len(d['competing_pids'])
    # Each busy loop had most of a core while its clip ran (2 cores, 1 torch thread).
    assert d['competing_cpu_s'] > 0.5 * d['loaded_wall_s'] > 0
    for pid in d['competing_pids']:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_loaded_cycles_alternate_with_the_unloaded_ones_on_the_same_problems(predictor):
    """Clip by clip, unloaded and loaded: the unloaded run is the one a single
    goal_cycles call over all clips gives (same cycles, same kept problems),
    and without a wall-time budget the loaded run publishes the same goal
    errors, so the load changes the times only."""
    from hmp_ros.bench.load import goal_cycles_beside_load
    clips = shipped_clips(2)
    config = OptimizationConfig.default().with_solver(wall_time=None, max_iterations=1)
    whole = bench_cycles.goal_cycles(predictor, clips, config, 6, reference_every=2)
    unloaded, loaded, competitors = goal_cycles_beside_load(predictor, clips, config, 6, 30,
                                                            reference_every=2, settle_s=0.2)
    assert len(unloaded.cycle_ms) == len(loaded.cycle_ms) == len(whole.cycle_ms) == 6
    assert unloaded.clips == loaded.clips == 2 and not loaded.problems
    assert [(p.clip, p.frame) for p in unloaded.problems] == \
        [(p.clip, p.frame) for p in whole.problems]
    np.testing.assert_allclose(unloaded.goal_error, whole.goal_error, rtol=1e-9)
    np.testing.assert_allclose(loaded.goal_error, unloaded.goal_error, rtol=1e-9)
    assert len(competitors) == 2
    for c in competitors:
        assert c['cpu_s'] > 0 and c['wall_s'] > 0
        with pytest.raises(ProcessLookupError):
            os.kill(c['pid'], 0)


def test_competing_process_burns_cpu_and_is_stopped():
    with CompetingProcess(settle_s=0.4) as competitor:
        pid = competitor.pid
        assert cpu_seconds(pid) > 0                # utime + stime
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_goal_cycles_rebuild_the_online_problem(predictor):
    """The kept problem is the one the online solver had: same goal (the true
    wrist 1 s ahead), same network prediction, and at delta = 0 the cost the
    online solver started from (on its cold first cycle)."""
    clip = shipped_clips(1)[0]
    config = OptimizationConfig.default().with_solver(wall_time=0.025)
    run = bench_cycles.goal_cycles(predictor, [clip], config, 4, reference_every=1)
    assert len(run.cycle_ms) == 4 and len(run.problems) == 4
    truth = clip.goal_points()
    for problem in run.problems:
        assert problem.frame + 30 < len(clip)
        np.testing.assert_allclose(problem.goal, truth[problem.frame + 30])
        assert problem.goal_index == KEY_POINT_INDEX['rWrist']
    first = run.problems[0]
    assert first.frame == predictor.observed - 1 and not first.warm_started
    assert all(p.warm_started for p in run.problems[1:])
    motion_problem, network = bench_cycles.build_goal_problem(predictor, first, config)
    from hmp_ros import state as state_layout
    np.testing.assert_allclose(state_layout.expmap_to_urdf(network.numpy()), first.network_urdf,
                               atol=1e-6)
    with torch.no_grad():
        cost_zero = float(motion_problem.evaluate({'delta': motion_problem.zero_delta()}).total)
    assert cost_zero == pytest.approx(first.gn_cost_initial, rel=1e-4)
    reference = bench_cycles.solve_goal_reference(
        predictor, first, bench_cycles.reference_config(OptimizationConfig.default(), 10))
    assert reference['cost'] < cost_zero and not reference['fell_back']
    assert reference['network_mismatch'] < 1e-6


def test_goal_cycles_with_a_stride_cycle_every_nth_frame(predictor):
    # As a node at 10 Hz on a 30 Hz stream: every frame enters the history, a cycle
    # runs on every third, and its warm start is three frames old.
    clip = shipped_clips(1)[0]
    config = OptimizationConfig.default().with_solver(wall_time=0.05)
    run = bench_cycles.goal_cycles(predictor, [clip], config, 3, reference_every=1, stride=3)
    frames = [p.frame for p in run.problems]
    assert len(run.cycle_ms) == 3 and np.diff(frames).tolist() == [3, 3]
    assert frames[0] == predictor.observed - 1
    with pytest.raises(ValueError, match='stride'):
        bench_cycles.goal_cycles(predictor, [clip], config, 3, stride=0)


def test_reaching_clips_contain_their_window_and_goal():
    from hmp_ros.dataset import load_motions
    from hmp_ros.evaluation.experiments import reaching_windows

    data = shared_data.require_shared_data()
    clips = reaching_clips(data, 3, 30.0)
    assert len(clips) == 3
    archives = [data / f'{c}.tar.xz' for c in
                ('raise-up-right-hand', 'raise-up-left-hand', 'raise-up-both-hands')]
    windows = {w.motion.name: w for w in reaching_windows(
        load_motions(archives, split='test', progress=False))}
    for clip in clips:
        window = windows[clip.name]
        assert clip.goal_key_point == window.wrist
        # The goal of the window's cycle is the reaching experiment's goal.
        goal = clip.goal_points()[clip.first_cycle + 30]
        np.testing.assert_allclose(goal, window.truth_points[-1, KEY_POINT_INDEX[window.wrist]],
                                   atol=1e-6)


def test_flops_follow_the_weight_shapes(predictor):
    h = predictor.spec.network.hidden
    layers = predictor.spec.network.layers
    expected = 3 * h * 132 + 3 * h * h + (layers - 1) * 2 * 3 * h * h + 66 * h
    assert step_weights(predictor.decoder) == expected
    flops = rollout_flops(predictor.decoder, 30)
    assert flops['steps'] == 29
    assert flops['total'] == 4 * expected * 29
    big = _paper_predictor(predictor)
    assert step_weights(big.decoder) == 3 * 1000 * 132 + 3 * 1000 * 1000 + 2 * 2 * 3 * 1000 * 1000 \
        + 66 * 1000


def test_targets_flags():
    report = {'goal_cycle': {'p95': 33.0, 'goal_error_m_median': 0.031, 'cost_ratio': None},
              'joint_cycle': {'p95': 99.0, 'collisions': 2, 'cost_ratio': 1.05},
              'speedup': {'goal': 10.0, 'joint': 9.99},
              'details': {'loaded_p95_ratio': 2.5},
              'predict': {'8': {'p95': 50.0}}}
    rows = {t['key']: t['passed'] for t in targets(report)}
    assert rows == {'goal_p95': True, 'goal_error': False, 'goal_cost_ratio': None,
                    'joint_cost_ratio': True, 'joint_p95': True, 'joint_collisions': False,
                    'speedup_goal': True, 'speedup_joint': False, 'loaded_p95': False,
                    'predict8_p95': True}


def _run(argv, capsys):
    code = main(argv)
    return code, capsys.readouterr().err


def test_errors_are_one_line(tmp_path, capsys):
    code, err = _run(['bench', '--out', str(tmp_path), '--model', str(tmp_path / 'none.safetensors')],
                     capsys)
    assert code == 1 and 'no such checkpoint' in err
    a_file = tmp_path / 'file'
    a_file.write_text('x')
    code, err = _run(['bench', '--out', str(a_file), '--quick'], capsys)
    assert code == 1 and 'not a directory' in err
    code, err = _run(['bench', '--out', str(tmp_path), '--data', str(tmp_path / 'missing')], capsys)
    assert code == 1 and 'no such directory' in err
    code, err = _run(['bench', '--out', str(tmp_path), '--data', str(tmp_path)], capsys)
    assert code == 1 and 'raise-up-right-hand.tar.xz' in err
    code, err = _run(['bench', '--out', str(tmp_path), '--clips', '0'], capsys)
    assert code == 1 and '--clips must be positive' in err
    code, err = _run(['bench', '--out', str(tmp_path), '--budget', '-1'], capsys)
    assert code == 1 and '--budget must be positive' in err
    code, err = _run(['bench', '--out', str(tmp_path), '--shipped-bags', '--data', str(tmp_path)],
                     capsys)
    assert code == 1 and 'exclude each other' in err
    bad = tmp_path / 'opt.yaml'
    bad.write_text('delta_mode: jerk\n')
    code, err = _run(['bench', '--out', str(tmp_path), '--config', str(bad)], capsys)
    assert code == 1 and 'delta_mode must be one of' in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'bench.json').exists()


def test_shipped_bags_fallback_settings(tmp_path):
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices['bench']
    bench_command.configure(sub)
    args = parser.parse_args(['bench', '--out', str(tmp_path), '--shipped-bags', '--quick',
                              '--cycles', '5'])
    settings = bench_command.settings_from_args(args)
    assert settings.data is None and settings.quick and settings.cycles == 5
    assert settings.clips == 2 and settings.threads == 1 and settings.budget == 0.025
    goal, walk, joint, source = _clips(settings, 30.0)
    assert source.startswith('shipped') and len(goal) == 2 and len(joint) == 1
    assert all(c.first_cycle == 0 and c.goal_key_point == 'rWrist' for c in goal)
    assert len(joint[0]) == 150


def test_help_lists_bench(capsys):
    with pytest.raises(SystemExit):
        main(['--help'])
    assert 'bench' in capsys.readouterr().out
