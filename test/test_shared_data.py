"""The gate of the tests that need ../shared: skip locally, fail under CI."""

from pathlib import Path

import pytest

import shared_data


@pytest.fixture
def missing(monkeypatch, tmp_path):
    monkeypatch.setattr(shared_data, 'SHARED_DATA', tmp_path / 'no' / 'bandai-namco-2')
    monkeypatch.delenv('CI', raising=False)
    monkeypatch.delenv('HMP_REQUIRE_SHARED_DATA', raising=False)
    return monkeypatch


def test_missing_data_skips_with_the_reason(missing):
    with pytest.raises(pytest.skip.Exception, match='shared motion data not found at .*/no/'):
        shared_data.require_shared_data()


@pytest.mark.parametrize('name, value', [('CI', 'true'), ('HMP_REQUIRE_SHARED_DATA', '1')])
def test_missing_data_fails_under_ci(missing, name, value):
    missing.setenv(name, value)
    with pytest.raises(pytest.fail.Exception, match='shared motion data not found'):
        shared_data.require_shared_data()


def test_present_data_is_returned(monkeypatch, tmp_path):
    (tmp_path / 'walk.tar.xz').write_bytes(b'')
    monkeypatch.setattr(shared_data, 'SHARED_DATA', tmp_path)
    assert shared_data.require_shared_data() == tmp_path


def test_every_test_reaches_shared_through_the_gate():
    """No test module finds ../shared on its own (it would bypass skip/fail)."""
    root = Path(__file__).resolve().parent
    offenders = []
    for path in root.rglob('*.py'):
        if path.name in ('shared_data.py', Path(__file__).name):
            continue
        text = path.read_text()
        if "'shared'" in text or '"shared"' in text or 'shared/data' in text:
            offenders.append(str(path.relative_to(root)))
    assert offenders == [], offenders
