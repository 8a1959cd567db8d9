"""Fixtures of real data for the core tests."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import shared_data


@pytest.fixture(autouse=True, scope='session')
def _one_thread():
    # Two cores are shared by the whole suite; keep torch from oversubscribing.
    torch.set_num_threads(1)


@pytest.fixture(scope='session')
def shared_dir() -> Path:
    return shared_data.require_shared_data()


@pytest.fixture(scope='session')
def test_split_clips(tmp_path_factory) -> list:
    """Two test-split clips of every content, never used to develop the converter."""
    from hmp_ros.dataset import is_test_file

    target = tmp_path_factory.mktemp('bvh_test_split')
    clips = []
    for content in shared_data.CONTENTS:
        names = [n for n in shared_data.archive_members(content)
                 if is_test_file(Path(n).stem)]
        clips += shared_data.extract(content, shared_data.stable_pick(names, 2, 'convert'),
                                     target)
    return clips


@pytest.fixture(scope='session')
def sample_bag() -> Path:
    return shared_data.REPO_ROOT / 'bags' / 'sample_synth.mcap'
