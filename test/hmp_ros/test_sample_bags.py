"""The real walking bags shipped in bags/: test split only, attributed, loadable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import shared_data
from hmp_ros.bag_io import read_human_bag
from hmp_ros.dataset import content_of, is_test_file
from hmp_ros.kinematics import HumanModel
from hmp_ros.sample_bags import shipped_bags_dir, shipped_walking_bags

BAGS = shared_data.REPO_ROOT / 'bags'


def test_shipped_walking_bags_are_found_in_the_source_tree():
    bags = shipped_walking_bags()
    assert shipped_bags_dir() == BAGS
    # Every dataset bag in bags/ is listed (nothing hides from the checks below).
    dataset_bags = sorted(p.name for p in BAGS.iterdir() if p.name.startswith('dataset-2_'))
    assert sorted(p.name for p in bags) == dataset_bags
    assert 3 <= len(bags) <= 5
    assert sum(content_of(p.stem) == 'walk' for p in bags) >= 3
    assert bags[0].stem.startswith('dataset-2_walk_')  # straight walks first
    assert sum(p.stat().st_size for p in bags) <= 5 * 1024 * 1024


@pytest.mark.parametrize('bag', shipped_walking_bags(), ids=lambda p: p.stem)
def test_each_shipped_bag_is_a_test_split_clip_that_loads(bag):
    assert is_test_file(bag.stem), f'{bag.name} is a training-split clip'
    readme = (BAGS / 'README.md').read_text()
    assert f'`{bag.name}`' in readme and f'data/{bag.stem}.bvh' in readme
    recording = read_human_bag(bag)
    seconds = (recording.stamps_ns[-1] - recording.stamps_ns[0]) / 1e9
    assert seconds >= 6.0
    rate = (len(recording) - 1) / seconds
    assert abs(rate - 30.0) < 0.01
    human = HumanModel.from_urdf_string(recording.urdf)
    points = human.key_points(recording.states)
    # A person walking: the pelvis covers metres, about 1 m above the floor.
    walked = np.linalg.norm(points[-1, 0, :2] - points[0, 0, :2])
    assert walked > 3.0
    assert 0.7 < float(np.median(points[:, 0, 2])) < 1.3


def test_readme_attribution():
    readme = (BAGS / 'README.md').read_text()
    for words in ('Bandai-Namco-Research-Motiondataset-2', 'Bandai Namco Research Inc.',
                  'CC BY-NC 4.0', 'test split', 'hmp convert', 'sample_synth.mcap'):
        assert words in readme, words


def test_a_shipped_bag_is_the_converters_output_of_its_source(tmp_path):
    """Provenance: converting the named source clip again gives the same motion."""
    from hmp_ros.commands.convert import convert_file

    bag = shared_data.stable_pick([p.name for p in shipped_walking_bags()], 1, 'provenance')[0]
    stem = Path(bag).stem
    [bvh] = shared_data.extract(content_of(stem), [f'data/{stem}.bvh'], tmp_path / 'bvh')
    fresh = read_human_bag(convert_file(bvh, tmp_path / 'fresh.mcap', 'mcap', None, False))
    shipped = read_human_bag(BAGS / bag)
    np.testing.assert_array_equal(fresh.stamps_ns, shipped.stamps_ns)
    np.testing.assert_allclose(fresh.states, shipped.states, atol=1e-9)
    assert fresh.urdf == shipped.urdf


@pytest.mark.parametrize('bag', shipped_walking_bags(), ids=lambda p: p.stem)
def test_each_shipped_bag_reproduces_the_captures_key_joints(bag, tmp_path):
    """The subject-independent retargeting loses nothing: ≤ 1 mm from the capture."""
    from hmp_ros.bvh import read_bvh
    from hmp_ros.retarget import capture_key_points

    [bvh] = shared_data.extract(content_of(bag.stem), [f'data/{bag.stem}.bvh'], tmp_path)
    recording = read_human_bag(bag)
    points = HumanModel.from_urdf_string(recording.urdf).key_points(recording.states)
    error = np.linalg.norm(points - capture_key_points(read_bvh(bvh)), axis=-1)
    assert error.max() < 0.001
