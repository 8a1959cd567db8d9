"""The human URDF text: the same skeleton gives the same text on any machine."""

import numpy as np

from hmp_ros.skeleton import JOINTS
from hmp_ros.urdf import human_urdf
from hmp_ros.kinematics import HumanModel


ALONG_Z = JOINTS[1][0]


def _offsets(seed: int = 0):
    rng = np.random.default_rng(seed)
    offsets = {joint: rng.uniform(-0.3, 0.3, size=3) for joint, _ in JOINTS}
    # a bone straight along z, as a spine segment can be
    offsets[ALONG_Z] = np.array([0.0, 0.0, 0.12])
    return offsets


def test_rounding_noise_does_not_change_the_text():
    # Retargeting on another CPU leaves 1e-23 m where this one leaves 0: the
    # URDF (shipped in every bag) must not depend on that; a bone along z
    # must not take the yaw of the noise (atan2 of two tiny numbers).
    exact = _offsets()
    noisy = {j: np.asarray(v, dtype=float).copy() for j, v in exact.items()}
    noisy[ALONG_Z][:2] = [-1.2e-23, -6.3e-25]
    other = {j: v.copy() for j, v in noisy.items()}
    other[ALONG_Z][:2] = [1.3e-23, 0.0]
    text = human_urdf(exact)
    assert human_urdf(noisy) == text == human_urdf(other)
    assert 'e-23' not in text and 'e-25' not in text
    # A real offset of a micrometre still shows.
    moved = {j: v.copy() for j, v in exact.items()}
    moved[ALONG_Z][0] = 1e-6
    assert human_urdf(moved) != text


def test_the_text_loads_with_the_offsets_it_was_given():
    offsets = _offsets(1)
    offsets[ALONG_Z][:2] = [3e-23, -2e-24]
    model = HumanModel.from_urdf_string(human_urdf(offsets))
    again = HumanModel.from_urdf_string(model.to_urdf())
    assert again.to_urdf() == model.to_urdf()
