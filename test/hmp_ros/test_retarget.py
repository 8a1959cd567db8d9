import numpy as np
import pytest

from hmp_ros.bvh import BvhError, read_bvh
from hmp_ros import rotations, state
from hmp_ros.kinematics import HumanModel
from hmp_ros.retarget import capture_key_points, resample, retarget, state_from_positions
from hmp_ros.skeleton import JOINTS, STATE_DIM


def test_key_joints_match_the_capture_on_unseen_test_clips(test_split_clips):
    assert len(test_split_clips) >= 14
    for path in test_split_clips:
        clip = read_bvh(path)
        result = retarget(clip)
        # Through the URDF, as a consumer of the bag would do it.
        model = HumanModel.from_urdf_string(result.model.to_urdf())
        error = np.linalg.norm(model.key_points(result.states) - capture_key_points(clip), axis=-1)
        assert error.max() < 0.001, path.name                # 1 mm, every frame and joint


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


def _joint_angles(states: np.ndarray) -> np.ndarray:
    """(F, 20) rotation angle of every joint (the norm of its exp-map)."""
    expmap = state.urdf_to_expmap(states, time_axis=0)[:, 6:].reshape(len(states), 20, 3)
    return np.linalg.norm(expmap, axis=-1)


def test_joint_angles_are_small_and_far_from_pi_on_every_subject(test_split_clips):
    names = [j for j, _ in JOINTS]
    standing = {}
    for path in test_split_clips:
        states = retarget(read_bvh(path)).states
        angles = _joint_angles(states)
        # Ordinary motion never brings a joint near the exp-map's singularity.
        assert angles.max() < 2.8, (path.name, names[int(angles.max(0).argmax())])
        if 'raise-up' in path.name:       # these clips start standing still
            standing[path.name] = angles[0]
    assert len(standing) >= 3
    first = np.array(list(standing.values()))
    spine = [names.index(j) for j in ('pelvis', 'torso', 'neck', 'head')]
    arms = [names.index(j) for j in ('lShoulder', 'rShoulder')]
    # Standing: the spine near zero for every subject, the arms about a quarter
    # turn down from the zero pose's arms-out, nothing else beyond 1.25 rad.
    assert first[:, spine].max() < 0.6
    assert (0.9 < first[:, arms]).all() and (first[:, arms] < 1.6).all()
    others = [i for i in range(20) if i not in arms]
    assert first[:, others].max() < 1.25


def test_zero_pose_gives_zero_angles_and_positions_round_trip():
    model = HumanModel.default()
    rng = np.random.default_rng(4)
    zero = np.zeros((5, STATE_DIM))
    zero[:, :3] = rng.normal(size=(5, 3))
    zero[:, 3:6] = rng.uniform(-1.0, 1.0, size=(5, 3))        # any base pose
    recovered = state_from_positions(model, model.joint_positions(zero))
    np.testing.assert_allclose(recovered[:, 6:], 0.0, atol=1e-9)
    np.testing.assert_allclose(rotations.euler_xyz_to_matrix(recovered[:, 3:6]),
                               rotations.euler_xyz_to_matrix(zero[:, 3:6]), atol=1e-9)
    # A moving body (joints twisted too): positions alone give back every joint position.
    moving = zero.copy()
    moving[:, 6:] = rng.uniform(-0.8, 0.8, size=(5, STATE_DIM - 6))
    points = model.joint_positions(moving)
    again = model.joint_positions(state_from_positions(model, points))
    np.testing.assert_allclose(again, points, atol=1e-9)
