"""The leave-one-style-out script's configuration syntax (NAME=AUGMENT[+skip][+LxH])."""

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
    assert loso.parse_augment('all+skip+3x128') == ('all', True, (3, 128))
    assert loso.parse_augment('all+2x192+skip') == ('all', True, (2, 192))


def test_defaults_are_the_shipped_network(loso):
    assert loso.parse_augment('mirror,scale,noise@0.5') == ('mirror,scale,noise@0.5', False,
                                                          loso.DEFAULT_NETWORK)


@pytest.mark.parametrize('spec', ['all+skp', 'all+3x', 'all+0x128', 'all+x128'])
def test_unknown_options_are_refused(loso, spec):
    with pytest.raises(ValueError, match='unknown option'):
        loso.parse_augment(spec)
