import numpy as np
import pytest

from hmp_ros.bvh import BvhError, read_bvh
from hmp_ros.kinematics import HumanModel
from hmp_ros.retarget import capture_key_points, resample, retarget


def test_key_joints_match_the_capture_on_unseen_test_clips(test_split_clips):
    assert len(test_split_clips) >= 14
    for path in test_split_clips:
        clip = read_bvh(path)
        result = retarget(clip)
        # Through the URDF, as a consumer of the bag would do it.
        model = HumanModel.from_urdf_string(result.model.to_urdf())
        error = np.linalg.norm(model.key_points(result.states) - capture_key_points(clip), axis=-1)
        assert error.mean(axis=0).max() < 0.03, path.name    # 3 cm mean per joint
        assert error.max() < 0.03, path.name


def test_subject_segments_come_from_the_file(test_split_clips):
    clip = read_bvh(test_split_clips[0])
    model = retarget(clip).model
    # Forearm length equals the capture's LowerArm -> Hand bone (cm -> m).
    bone = np.linalg.norm(clip.local_translations()[0, clip.index('Hand_L')]) * 0.01
    assert np.linalg.norm(model.offsets['lWrist']) == pytest.approx(bone, rel=1e-9)
    # Left joints are on +X at the zero pose, the sole is below the base.
    assert model.offsets['lShoulder'][0] > 0 > model.offsets['rShoulder'][0]
    assert 0.7 < model.height() < 1.1


def test_z_is_up_and_metres(test_split_clips):
    clip = read_bvh(test_split_clips[0])
    points = capture_key_points(clip)
    ankles, pelvis = points[:, 7:9, 2], points[:, 0, 2]
    assert (pelvis > ankles.max(axis=1) + 0.5).all()
    assert 0.7 < pelvis.mean() < 1.2


def test_skeleton_that_cannot_be_mapped(tmp_path, test_split_clips):
    text = test_split_clips[0].read_text().replace('Hand_L', 'Paw_L')
    path = tmp_path / 'paw.bvh'
    path.write_text(text)
    with pytest.raises(BvhError, match='missing joints Hand_L'):
        retarget(read_bvh(path))


def test_resample_keeps_endpoints_and_interpolates_rotations():
    times = np.array([0.0, 1.0])
    states = np.zeros((2, 66))
    states[1, :3] = [1.0, 2.0, 3.0]
    states[1, 5] = 1.0                     # base yaw 0 -> 1 rad
    out, new_times = resample(states, times, 4.0)
    np.testing.assert_allclose(new_times, [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(out[2, :3], [0.5, 1.0, 1.5])
    np.testing.assert_allclose(out[:, 5], [0, 0.25, 0.5, 0.75, 1.0], atol=1e-9)
