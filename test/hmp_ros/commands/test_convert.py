import subprocess
import sys

import numpy as np

from hmp_ros.bag_io import read_human_bag
from hmp_ros.bvh import read_bvh
from hmp_ros.cli import main
from hmp_ros.kinematics import HumanModel
from hmp_ros.retarget import capture_key_points
from hmp_ros.skeleton import STATE_NAMES


def test_converted_bag_reproduces_the_capture(tmp_path, test_split_clips):
    clip_path = test_split_clips[2]
    bag = tmp_path / 'clip.mcap'
    assert main(['convert', str(clip_path), '--out', str(bag)]) == 0
    recording = read_human_bag(bag)
    clip = read_bvh(clip_path)
    assert len(recording) == len(clip.frames)
    np.testing.assert_allclose(np.diff(recording.stamps_ns), 1e9 * clip.frame_time, atol=2)
    model = HumanModel.from_urdf_string(recording.urdf)
    error = np.linalg.norm(model.key_points(recording.states) - capture_key_points(clip), axis=-1)
    assert error.mean(axis=0).max() < 0.03


def test_directory_input_with_sqlite3_and_resampling(tmp_path, test_split_clips):
    source = tmp_path / 'in'
    source.mkdir()
    for clip in test_split_clips[:2]:
        (source / clip.name).write_bytes(clip.read_bytes())
    out = tmp_path / 'bags'
    assert main(['convert', str(source), '--out', str(out), '--storage', 'sqlite3',
                 '--rate', '15']) == 0
    bags = sorted(out.iterdir())
    assert [b.name for b in bags] == [c.stem + '.db3' for c in sorted(test_split_clips[:2])]
    recording = read_human_bag(bags[0])
    np.testing.assert_allclose(np.diff(recording.stamps_ns), 1e9 / 15, atol=2)
    frames = len(read_bvh(sorted(test_split_clips[:2])[0]).frames)
    assert abs(len(recording) - (frames - 1) / 2 - 1) <= 1


def test_bad_input_gives_one_error_line_and_no_bag(tmp_path, test_split_clips):
    truncated = tmp_path / 'truncated.bvh'
    truncated.write_text(test_split_clips[0].read_text()[:5000])
    out = tmp_path / 'out.mcap'
    proc = subprocess.run([sys.executable, '-m', 'hmp_ros.cli', 'convert', str(truncated),
                           '--out', str(out)], capture_output=True, text=True)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(truncated) in lines[0] and 'truncated' in lines[0]
    assert list(tmp_path.iterdir()) == [truncated]          # nothing partial left


def test_a_bad_file_in_a_directory_fails_the_run_but_keeps_good_bags(tmp_path, test_split_clips):
    source = tmp_path / 'in'
    source.mkdir()
    (source / 'good.bvh').write_bytes(test_split_clips[0].read_bytes())
    (source / 'bad.bvh').write_text('not a bvh')
    out = tmp_path / 'bags'
    assert main(['convert', str(source), '--out', str(out)]) == 1
    assert [p.name for p in out.iterdir()] == ['good.mcap']
    assert read_human_bag(out / 'good.mcap').states.shape[1] == len(STATE_NAMES)


def test_an_existing_bag_is_kept_unless_overwrite(tmp_path, test_split_clips, capsys):
    bag = tmp_path / 'clip.mcap'
    assert main(['convert', str(test_split_clips[0]), '--out', str(bag)]) == 0
    before = bag.read_bytes()
    assert main(['convert', str(test_split_clips[0]), '--out', str(bag)]) == 1
    assert 'pass --overwrite' in capsys.readouterr().err and bag.read_bytes() == before
    assert main(['convert', str(test_split_clips[0]), '--out', str(bag), '--overwrite']) == 0
