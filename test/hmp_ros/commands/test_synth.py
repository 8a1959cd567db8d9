import numpy as np

from hmp_ros.bag_io import read_human_bag
from hmp_ros.cli import main
from hmp_ros.kinematics import HumanModel
from hmp_ros.synth import synthesize


def test_deterministic_by_seed():
    np.testing.assert_array_equal(synthesize(8, seed=3), synthesize(8, seed=3))
    assert np.abs(synthesize(8, seed=3) - synthesize(8, seed=4)).max() > 0.1


def test_motion_is_smooth_and_physically_plausible():
    states = synthesize(30, seed=1)
    points = HumanModel.default().key_points(states)
    speed = np.linalg.norm(np.diff(points, axis=0), axis=-1) * 30
    assert speed.max() < 6.0                          # m/s of any key joint
    accel = np.linalg.norm(np.diff(points, 2, axis=0), axis=-1) * 900
    assert accel.max() < 60.0                         # m/s^2, no jumps
    assert points[..., 2].min() > -0.05               # nothing below the floor
    travelled = np.linalg.norm(np.diff(points[:, 0, :2], axis=0), axis=-1).sum()
    assert travelled > 3.0                            # it walks


def test_synth_command_writes_the_two_topics(tmp_path):
    bag = tmp_path / 'synth.mcap'
    assert main(['synth', '--out', str(bag), '--seconds', '3', '--seed', '2']) == 0
    recording = read_human_bag(bag)
    assert len(recording) == 91
    assert HumanModel.from_urdf_string(recording.urdf).key_points(recording.states).shape == (91, 9, 3)
    np.testing.assert_allclose(recording.states, synthesize(3, seed=2))


def test_shipped_sample_bag_is_a_synthetic_motion(sample_bag):
    recording = read_human_bag(sample_bag)
    np.testing.assert_allclose(recording.states, synthesize(20, seed=0), atol=1e-12)


def test_synthetic_bones_are_untwisted_like_retargeted_captures(test_split_clips, tmp_path):
    # The exp-map channels that a retargeted capture leaves at zero in every frame
    # (each bone by its minimal rotation: no twist about it) stay zero in synth.
    from hmp_ros import state as state_layout
    from hmp_ros.dataset import load_motions

    capture = load_motions(test_split_clips[:2], cache_dir=tmp_path, progress=False)
    still = np.all([np.abs(m.expmap).max(axis=0) < 1e-9 for m in capture], axis=0)
    assert still.sum() >= 8
    synth = state_layout.urdf_to_expmap(synthesize(20, seed=0), time_axis=0)
    assert np.abs(synth[:, still]).max() < 1e-9
    # the same joint positions as the Euler chains they come from: it still walks and reaches
    points = HumanModel.default().key_points(synthesize(20, seed=0))
    assert np.ptp(points[:, 1:3, 2]) > 0.15           # a wrist rises by more than 15 cm


def test_an_existing_bag_is_kept_unless_overwrite(tmp_path, capsys):
    bag = tmp_path / 'synth.mcap'
    assert main(['synth', '--out', str(bag), '--seconds', '1']) == 0
    before = bag.read_bytes()
    assert main(['synth', '--out', str(bag), '--seconds', '2']) == 1
    assert 'pass --overwrite' in capsys.readouterr().err and bag.read_bytes() == before
    assert main(['synth', '--out', str(bag), '--seconds', '2', '--overwrite']) == 0
    assert len(read_human_bag(bag)) == 61
