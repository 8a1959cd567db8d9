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
