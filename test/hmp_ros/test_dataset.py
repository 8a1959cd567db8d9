
import numpy as np
import pytest

import shared_data
from hmp_ros import dataset
from hmp_ros.dataset import (DataError, is_test_file, load_motions, make_windows,
                             split_motions, validation_split)


def test_test_split_is_about_ten_percent_of_every_content(shared_dir):
    for content in shared_data.CONTENTS:
        names = [n.rsplit('/', 1)[-1][:-4] for n in shared_data.archive_members(content)]
        fraction = np.mean([is_test_file(n) for n in names])
        assert 0.05 < fraction < 0.16, (content, fraction)


def test_split_is_deterministic_and_disjoint(sample_bag):
    names = [f'dataset-2_walk_normal_{i:03d}' for i in range(300)]
    first = [is_test_file(n) for n in names]
    assert first == [is_test_file(n) for n in names]
    assert 10 < sum(first) < 50


def test_loads_bvh_with_cache_and_bags(tmp_path, test_split_clips, sample_bag):
    cache = tmp_path / 'cache'
    clips = test_split_clips[:2]
    motions = load_motions(clips + [sample_bag], cache_dir=cache, progress=False)
    assert [m.name for m in motions] == [c.stem for c in clips] + ['sample_synth']
    assert motions[0].content == shared_data.CONTENTS[0] and motions[-1].content == 'synthetic'
    cached = sorted((cache / 'converted').iterdir())
    assert len(cached) == 2
    again = load_motions(clips, cache_dir=cache, progress=False)
    np.testing.assert_array_equal(again[0].states, motions[0].states)
    np.testing.assert_allclose(again[0].model.offset_array, motions[0].model.offset_array)
    assert sorted((cache / 'converted').iterdir()) == cached     # nothing converted twice


def test_split_filter_before_loading(tmp_path, test_split_clips, sample_bag):
    motions = load_motions(test_split_clips[:3] + [sample_bag], cache_dir=tmp_path,
                           progress=False, split='test')
    assert all(m.is_test for m in motions) and len(motions) == 3
    assert split_motions(motions, 'train') == []
    with pytest.raises(ValueError):
        split_motions(motions, 'validation')


def test_validation_split_is_by_file():
    motions = [dataset.Motion(f'clip_{i}', 'walk', '', 30.0, np.zeros((2, 66)), None)
               for i in range(200)]
    train, val = validation_split(motions, 0.1)
    assert 8 < len(val) < 35 and len(train) + len(val) == 200
    assert not {m.name for m in train} & {m.name for m in val}


def test_windows_are_continuous_exp_maps(sample_bag, tmp_path):
    motion = load_motions([sample_bag], cache_dir=tmp_path, progress=False)[0]
    windows, index = make_windows([motion], 30, 30, stride=7, return_index=True)
    assert windows.shape == (len(range(0, len(motion) - 60 + 1, 7)), 60, 66)
    assert windows.dtype == np.float32
    np.testing.assert_allclose(windows[3], motion.expmap[index[3, 1]:index[3, 1] + 60], atol=1e-6)
    assert np.abs(np.diff(windows, axis=1)).max() < 0.5


def test_short_clips_are_padded_by_holding_the_first_frame():
    states = np.linspace(0, 1, 10)[:, None] * np.ones((1, 66))
    motion = dataset.Motion('short', 'unknown', '', 30.0, states, None)
    assert make_windows([motion], 30, 30).shape[0] == 0
    padded = make_windows([motion], 30, 30, pad=True)
    assert padded.shape == (1, 60, 66)
    np.testing.assert_allclose(padded[0, :51, 0], 0.0)
    np.testing.assert_allclose(padded[0, -1, 0], 1.0, atol=1e-6)


def test_bad_paths_are_reported(tmp_path):
    with pytest.raises(DataError, match='no such file'):
        load_motions([tmp_path / 'absent.mcap'], progress=False)
    other = tmp_path / 'notes.txt'
    other.write_text('x')
    with pytest.raises(DataError, match='not a bag'):
        load_motions([other], progress=False)
    bad = tmp_path / 'bad.bvh'
    bad.write_text('HIERARCHY\nROOT')
    with pytest.raises(DataError, match='bad.bvh'):
        load_motions([bad], cache_dir=tmp_path, progress=False)


def test_still_start_prepends_rest_only_to_clips_that_start_at_rest():
    from hmp_ros.kinematics import HumanModel
    from hmp_ros.synth import synthesize

    model = HumanModel.default()
    standing = synthesize(3, seed=0)                   # starts standing
    walking = standing.copy()
    walking[:, 0] += np.arange(len(walking)) * 0.05    # 1.5 m/s from the first frame
    rest = dataset.Motion('rest', 'unknown', '', 30.0, standing, model)
    moving = dataset.Motion('moving', 'unknown', '', 30.0, walking, model)
    assert dataset.starts_at_rest(rest) and not dataset.starts_at_rest(moving)
    plain = make_windows([rest, moving], 30, 30, stride=1)
    padded, index = make_windows([rest, moving], 30, 30, stride=1, still_start=29,
                                 return_index=True)
    assert len(padded) == len(plain) + 29
    first = padded[(index[:, 0] == 0) & (index[:, 1] == 0)][0]
    np.testing.assert_allclose(first[:30], np.repeat(first[:1], 30, axis=0))   # held still
    np.testing.assert_allclose(first[29], rest.expmap[0], atol=1e-6)


def test_scoring_motions_are_the_test_split_or_one_styles_training_clips(tmp_path):
    from pathlib import Path
    names = shared_data.archive_members('walk')

    def pick(test: bool, style: str, count: int):
        chosen = [n for n in names if is_test_file(Path(n).stem) == test
                  and dataset.style_of(Path(n).stem) == style]
        return shared_data.stable_pick(chosen, count, 'scoring')

    clips = tmp_path / 'clips'
    for member in (pick(False, 'elderly', 2), pick(False, 'normal', 1), pick(True, 'elderly', 1)):
        shared_data.extract('walk', member, clips)
    test_split = dataset.scoring_motions([clips], progress=False, cache_dir=tmp_path)
    assert [m.is_test for m in test_split] == [True]
    elderly = dataset.scoring_motions([clips], 'elderly', progress=False, cache_dir=tmp_path)
    assert len(elderly) == 2
    assert all(dataset.style_of(m.name) == 'elderly' and not m.is_test for m in elderly)
    with pytest.raises(DataError, match="style 'sleepy'"):
        dataset.scoring_motions([clips], 'sleepy', progress=False, cache_dir=tmp_path)
