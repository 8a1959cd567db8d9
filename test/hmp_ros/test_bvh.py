import numpy as np
import pytest

from hmp_ros.bvh import BvhError, read_bvh

TINY = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT B
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 5 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 0 0 0
1 2 3 90 0 0 0 0 0
"""


def test_forward_kinematics_of_a_tiny_skeleton(tmp_path):
    path = tmp_path / 'tiny.bvh'
    path.write_text(TINY)
    clip = read_bvh(path)
    assert clip.names == ['A', 'B'] and clip.rate == 2.0
    pos, rot = clip.global_transforms()
    np.testing.assert_allclose(pos[0, 1], [11, 2, 3])
    # A 90 degree Z rotation of the root swings B's offset from +X to +Y.
    np.testing.assert_allclose(pos[1, 1], [1, 12, 3], atol=1e-9)


def test_rotation_channels_apply_in_file_order(tmp_path):
    text = TINY.replace('1 2 3 90 0 0 0 0 0', '0 0 0 90 90 0 0 0 0')
    path = tmp_path / 'order.bvh'
    path.write_text(text)
    _, rot = read_bvh(path).global_transforms()
    rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    np.testing.assert_allclose(rot[1, 0], rz @ rx, atol=1e-12)


@pytest.mark.parametrize('text, message', [
    ('garbage', 'not a BVH'),
    (TINY[:120], 'truncated'),
    (TINY.replace('1 2 3 90 0 0 0 0 0\n', ''), 'truncated'),
    (TINY.replace('Zrotation Xrotation Yrotation\n    End', 'Zrotation Xrotation Wrotation\n    End'), 'bad channels'),
    (TINY.replace('Frames: 2', 'Frames: 0'), 'no frames'),
])
def test_bad_files_raise_an_error_naming_the_file(tmp_path, text, message):
    path = tmp_path / 'bad.bvh'
    path.write_text(text)
    with pytest.raises(BvhError, match=message) as info:
        read_bvh(path)
    assert str(path) in str(info.value)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(BvhError, match='cannot read'):
        read_bvh(tmp_path / 'absent.bvh')
    binary = tmp_path / 'binary.bvh'
    binary.write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(BvhError, match='cannot read'):
        read_bvh(binary)
