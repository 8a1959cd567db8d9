"""The leave-one-style-out script's configuration syntax (NAME=AUGMENT[+skip][+level][+LxH])."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / 'scripts' / 'leave_one_style_out.py'


@pytest.fixture(scope='module')
def loso():
    spec = importlib.util.spec_from_file_location('leave_one_style_out', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_options_in_any_order(loso):
    skip = ('--velocity-skip',)
    assert loso.parse_augment('all+skip+3x128') == ('all', skip, (3, 128))
    assert loso.parse_augment('all+2x192+skip') == ('all', skip, (2, 192))
    assert loso.parse_augment('all+level+skip') == ('all', ('--noise-level-input',) + skip,
                                                    loso.DEFAULT_NETWORK)
    assert loso.parse_augment('all+pw30+skip')[1] == ('--position-weight', '30') + skip


def test_defaults_are_the_shipped_network(loso):
    assert loso.parse_augment('mirror,scale,noise@0.5') == ('mirror,scale,noise@0.5', (),
                                                          loso.DEFAULT_NETWORK)


@pytest.mark.parametrize('spec', ['all+skp', 'all+3x', 'all+0x128', 'all+x128', 'all+pw', 'all+pw-1'])
def test_unknown_options_are_refused(loso, spec):
    with pytest.raises(ValueError, match='unknown option'):
        loso.parse_augment(spec)


def test_noise_items_become_train_options(loso):
    args = loso.training_arguments('mirror,noise2u@0.75+skip+level+2x64')
    assert args[:2] == ['--augment', 'mirror,noise']
    assert args[args.index('--hidden') + 1] == '64' and args[args.index('--layers') + 1] == '2'
    assert args[args.index('--noise-scale') + 1] == '2'
    assert args[args.index('--noise-fraction') + 1] == '0.75'
    assert {'--noise-uniform', '--velocity-skip', '--noise-level-input'} <= set(args)
    base = loso.training_arguments('mirror,noise0.5b0+skip')
    assert base[args.index('--augment') + 1] == 'mirror,noise'
    assert base[base.index('--noise-base-scale') + 1] == '0'
    assert base[base.index('--noise-scale') + 1] == '0.5'
    plain = loso.training_arguments('all')
    assert plain[:2] == ['--augment', 'all'] and '--noise-uniform' not in plain
    assert '--noise-scale' not in plain and '--velocity-skip' not in plain


def test_arguments_are_accepted_by_hmp_train(loso):
    """What the script builds, hmp train's own parser takes."""
    import argparse
    from hmp_ros.commands import train

    parser = argparse.ArgumentParser()
    train.configure(parser)
    parsed = parser.parse_args(['--data', 'x', '--out', 'm.safetensors']
                               + loso.training_arguments('mirror,noise2u@0.75+skip+level'))
    assert parsed.noise_uniform and parsed.noise_level_input and parsed.velocity_skip
    assert parsed.noise_scale == 2 and parsed.noise_fraction == 0.75
    assert parser.parse_args(['--data', 'x', '--out', 'm.safetensors', '--noise-base-scale', '0']
                             ).noise_base_scale == 0
    anchored = parser.parse_args(['--data', 'x', '--out', 'm.safetensors']
                                 + loso.training_arguments('all+skip+pw30+anchor'))
    assert anchored.noise_anchored and anchored.position_weight == 30
    assert not parsed.noise_anchored


def test_a_fold_trained_and_scored_with_one_start_is_not_trained_again(loso, tmp_path):
    """Re-scoring with the other start reuses the fold: its results under either
    start's directory say it was trained for the asked number of steps."""
    import argparse
    import json

    assert loso.results_name('pw30_8000', 'network') == 'pw30_8000'
    assert loso.results_name('pw30_8000', 'history') == 'pw30_8000_history'
    args = argparse.Namespace(results=tmp_path, steps=8000)
    assert not loso.trained_already(args, 'pw30_8000', 'elderly')
    (tmp_path / 'pw30_8000').mkdir()
    (tmp_path / 'pw30_8000' / 'elderly.json').write_text(json.dumps({'fold': {'steps': 8000}}))
    assert loso.trained_already(args, 'pw30_8000', 'elderly')
    assert not loso.trained_already(args, 'pw30_8000', 'normal')
    assert not loso.trained_already(argparse.Namespace(results=tmp_path, steps=400),
                                    'pw30_8000', 'elderly')


def test_the_summary_gives_each_folds_reaching_setting_and_their_mean(loso, tmp_path):
    import json

    def methods(net, zero, const, goal=None):
        m = {'network': {'body': [net]}, 'zero_velocity': {'body': [zero]},
             'constant_velocity': {'body': [const]}}
        if goal is not None:
            m['optimized_goal'] = {'body': [goal]}
        return m

    fold = tmp_path / 'pw30_8000_history'
    fold.mkdir()
    for style, goal, limb in (('active', 0.8, 1000.0), ('normal', 0.6, None),
                              ('elderly', 0.9, 100.0)):
        (fold / f'{style}.json').write_text(json.dumps(
            {'style': style, 'n_windows': 10, 'start': 'history',
             'fold': {'augment': 'all', 'steps': 8000, 'network': [3, 256]},
             'methods': methods(0.5, 2.0, 1.0)}))
        optimisation = {'base_position_control': 1.0}
        if limb is not None:
            optimisation['off_limb_control'] = limb
        if style == 'elderly':
            optimisation['off_limb_states'] = 'network'
        if style == 'active':
            optimisation.update(off_limb_states='network', standing_lower_body='held')
        (fold / f'{style}.reaching.json').write_text(json.dumps(
            {'n_windows': 64, 'optimization': optimisation,
             'methods': methods(1.0, 2.0, 1.5, goal)}))
    # Another study's JSON in the results tree is not a fold.
    (tmp_path / 'limb').mkdir()
    (tmp_path / 'limb' / 'off_limb_grid.json').write_text(json.dumps({'weights': [1.0]}))
    text = loso.summary(tmp_path)
    assert '## `limb`' not in text
    assert '| 0.80 | 0.50 (64, base 1, off-limb 1000 network, lower body held) |' in text
    assert '| 0.90 | 0.50 (64, base 1, off-limb 100 network) |' in text
    assert '| 0.60 | 0.50 (64, base 1, off-limb 1) |' in text     # before the setting existed
    assert 'goal-informed / network at 1 s over 3 folds: **0.767**' in text
