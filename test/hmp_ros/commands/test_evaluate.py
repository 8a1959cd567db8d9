import json

import numpy as np

from hmp_ros.bag_io import write_human_bag
from hmp_ros.cli import main
from hmp_ros.evaluation import baselines
from hmp_ros.evaluation.forecast import HORIZONS_MS
from hmp_ros.kinematics import HumanModel
from hmp_ros.synth import synthesize


def _bag(path, states):
    stamps = (np.arange(len(states)) * 1e9 / 30).astype(np.int64)
    write_human_bag(path, stamps, states, HumanModel.default().to_urdf())
    return path


def _evaluate(tmp_path, bag, *extra):
    out = tmp_path / 'report'
    assert main(['evaluate', '--experiment', 'forecast', '--data', str(bag), '--split', 'all',
                 '--no-model', '--out', str(out), '--cache-dir', str(tmp_path / 'c'), *extra]) == 0
    return out, json.loads((out / 'report.json').read_text())


def test_report_schema_table_and_plots(tmp_path, sample_bag, capsys):
    out, report = _evaluate(tmp_path, sample_bag)
    assert report['experiment'] == 'forecast'
    assert report['horizons_ms'] == list(map(float, HORIZONS_MS))
    assert report['files'] == ['sample_synth']
    assert report['n_windows'] == len(range(0, 601 - 60 + 1, 10))
    assert set(report['methods']) == {'zero_velocity', 'constant_velocity'}
    for rows in report['methods'].values():
        assert len(rows['body']) == len(rows['wrist']) == 8
        assert np.all(np.diff(rows['body']) > 0)          # error grows with the horizon
    printed = capsys.readouterr().out
    assert 'zero_velocity (b)' in printed and 'constant_velocity (w)' in printed
    assert (out / 'body_error.png').stat().st_size > 5000
    assert (out / 'wrist_error.png').stat().st_size > 5000


def test_zero_velocity_is_exact_for_a_person_standing_still(tmp_path):
    states = np.repeat(synthesize(1, seed=0)[:1], 90, axis=0)
    _, report = _evaluate(tmp_path, _bag(tmp_path / 'still.mcap', states))
    np.testing.assert_allclose(report['methods']['zero_velocity']['body'], 0.0, atol=1e-9)


def test_constant_velocity_is_exact_for_a_steady_glide(tmp_path):
    states = np.repeat(synthesize(1, seed=0)[:1], 90, axis=0)
    states[:, 0] += np.arange(90) * 0.02                    # 0.6 m/s along x
    _, report = _evaluate(tmp_path, _bag(tmp_path / 'glide.mcap', states))
    np.testing.assert_allclose(report['methods']['constant_velocity']['body'], 0.0, atol=1e-9)
    # Zero velocity falls behind by 9 joints x speed x horizon.
    np.testing.assert_allclose(report['methods']['zero_velocity']['body'],
                               9 * 0.6 * np.floor(np.array(HORIZONS_MS) * 0.03 + 0.5) / 30,
                               atol=1e-9)


def test_baselines_shapes():
    observed = np.random.default_rng(0).normal(size=(4, 30, 66))
    assert baselines.zero_velocity(observed, 7).shape == (4, 7, 66)
    cv = baselines.constant_velocity(observed, 7)
    np.testing.assert_allclose(cv[:, 1] - cv[:, 0], observed[:, -1] - observed[:, -2])


def test_errors_are_one_line(tmp_path, capsys):
    assert main(['evaluate', '--data', str(tmp_path / 'absent'), '--out', str(tmp_path / 'o')]) == 1
    assert 'no such file' in capsys.readouterr().err
    short = _bag(tmp_path / 'short.mcap', synthesize(1, seed=0))
    assert main(['evaluate', '--data', str(short), '--split', 'all', '--no-model',
                 '--out', str(tmp_path / 'o')]) == 1
    assert 'long enough' in capsys.readouterr().err


def test_the_start_is_chosen_and_recorded(tmp_path, sample_bag):
    """--start network scores the network's own first step; the baselines do not move."""
    from hmp_ros.resources import models_path

    reports = {}
    for start in ('history', 'network'):
        out = tmp_path / start
        assert main(['evaluate', '--data', str(sample_bag), '--split', 'all', '--out', str(out),
                     '--model', str(models_path('hmp_default.safetensors')), '--start', start,
                     '--cache-dir', str(tmp_path / 'c')]) == 0
        reports[start] = json.loads((out / 'report.json').read_text())
        assert reports[start]['start'] == start
    history, network = (reports[s]['methods'] for s in ('history', 'network'))
    assert history['constant_velocity'] == network['constant_velocity']
    assert not np.allclose(history['network']['body'], network['network']['body'])


def test_threads_must_be_positive(tmp_path, sample_bag, capsys):
    assert main(['evaluate', '--data', str(sample_bag), '--split', 'all', '--no-model',
                 '--threads', '0', '--out', str(tmp_path / 'o')]) == 1
    assert '--threads' in capsys.readouterr().err
