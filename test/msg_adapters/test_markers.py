"""MarkerArray <-> scene, with rclpy's message classes and rosbags' alike."""

import math

import numpy as np
import pytest
import torch

from hmp_ros.resources import config_path
from hmp_ros.scene import Box, Capsule, Cylinder, Scene, Sphere, load_scene
from hmp_ros.scene.primitives import rpy_to_matrix
from msg_adapters.markers import (ADD, CUBE, CYLINDER, DELETE, DELETEALL, SPHERE, MarkerScene,
                                  markers_from_scene, primitive_from_marker, scene_from_markers)


@pytest.fixture(params=['rclpy', 'rosbags'])
def classes(request):
    if request.param == 'rclpy':
        msg = pytest.importorskip('visualization_msgs.msg')
        return msg.MarkerArray, msg.Marker
    typesys = pytest.importorskip('rosbags.typesys')
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    return (store.types['visualization_msgs/msg/MarkerArray'],
            store.types['visualization_msgs/msg/Marker'])


def sample_points():
    return torch.tensor(np.random.default_rng(0).uniform(-1, 3, size=(300, 3)))


def test_round_trip_of_the_default_scene(classes):
    array_cls, marker_cls = classes
    scene = load_scene(config_path('scene_default.yaml'))
    msg = markers_from_scene(scene, array_cls, marker_cls, stamp_ns=1_500_000_000)
    assert isinstance(msg, array_cls)
    assert [m.action for m in msg.markers] == [DELETEALL, ADD, ADD, ADD]
    assert [m.type for m in msg.markers[1:]] == [SPHERE, CUBE, CYLINDER]
    assert msg.markers[1].header.frame_id == 'world' and msg.markers[1].header.stamp.sec == 1
    again = scene_from_markers(msg)
    assert [type(p) for p in again] == [Sphere, Box, Cylinder]
    pts = sample_points()
    torch.testing.assert_close(again.sdf(pts), scene.sdf(pts))


def test_rosbags_messages_survive_serialisation():
    typesys = pytest.importorskip('rosbags.typesys')
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    name = 'visualization_msgs/msg/MarkerArray'
    scene = Scene([Box([1, 2, 0.5], [0.4, 0.6, 1.0], rotation=rpy_to_matrix([0, 0, 0.7]))])
    msg = markers_from_scene(scene, store.types[name], store.types['visualization_msgs/msg/Marker'])
    back = store.deserialize_cdr(store.serialize_cdr(msg, name), name)
    pts = sample_points()
    torch.testing.assert_close(scene_from_markers(back).sdf(pts), scene.sdf(pts))


def marker(marker_cls, ns='obs', id=0, type=SPHERE, action=ADD, pos=(0, 0, 0), quat=(0, 0, 0, 1),
           scale=(1, 1, 1), frame='world'):
    from msg_adapters.markers import _message
    return _message(marker_cls, {
        'header': {'frame_id': frame}, 'ns': ns, 'id': id, 'type': type, 'action': action,
        'pose': {'position': dict(zip('xyz', map(float, pos))),
                 'orientation': dict(zip('xyzw', map(float, quat)))},
        'scale': dict(zip('xyz', map(float, scale)))})


def array(classes, *markers):
    from msg_adapters.markers import _message
    return _message(classes[0], {'markers': list(markers)})


def test_shapes_poses_and_sizes(classes):
    m = classes[1]
    yaw = math.pi / 2
    quat = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))  # x, y, z, w
    box = primitive_from_marker(marker(m, type=CUBE, pos=(1, 2, 3), quat=quat, scale=(2, 0.2, 0.4)))
    assert isinstance(box, Box) and box.name == 'obs/0'
    np.testing.assert_allclose(box.size, [2, 0.2, 0.4])
    np.testing.assert_allclose(box.rotation, rpy_to_matrix([0, 0, yaw]), atol=1e-12)
    # the long side lies along y after the turn
    d = box.sdf(torch.tensor([[1.0, 2.9, 3.0], [1.9, 2.0, 3.0]], dtype=torch.float64))
    np.testing.assert_allclose(d.numpy(), [-0.1, 0.8], atol=1e-9)
    # an ellipsoidal sphere marker is bounded by its largest diameter
    ball = primitive_from_marker(marker(m, type=SPHERE, scale=(0.4, 0.6, 0.5)))
    assert ball.radius == pytest.approx(0.3)
    cyl = primitive_from_marker(marker(m, type=CYLINDER, scale=(0.5, 0.3, 2.0)))
    assert isinstance(cyl, Cylinder) and cyl.radius == pytest.approx(0.25) and cyl.length == 2.0
    # a default (all-zero) orientation is taken as identity, as RViz does
    plain = primitive_from_marker(marker(m, type=CUBE, quat=(0, 0, 0, 0)))
    np.testing.assert_allclose(plain.rotation, np.eye(3))


def test_actions_add_modify_delete_deleteall(classes):
    m = classes[1]
    scene = MarkerScene()
    scene.update(array(classes, marker(m, id=0, pos=(0, 0, 0)), marker(m, id=1, pos=(5, 0, 0)),
                       marker(m, ns='other', id=0, pos=(9, 0, 0))))
    assert sorted(p.name for p in scene.scene) == ['obs/0', 'obs/1', 'other/0']
    scene.update(array(classes, marker(m, id=1, pos=(6, 0, 0))))  # ADD again = modify
    moved = {p.name: p for p in scene.scene}['obs/1']
    np.testing.assert_allclose(moved.center, [6, 0, 0])
    scene.update(array(classes, marker(m, id=0, action=DELETE)))
    assert sorted(p.name for p in scene.scene) == ['obs/1', 'other/0']
    scene.update(array(classes, marker(m, ns='other', action=DELETEALL)))  # only its namespace
    assert [p.name for p in scene.scene] == ['obs/1']
    scene.update(array(classes, marker(m, ns='', action=DELETEALL), marker(m, id=4)))
    assert [p.name for p in scene.scene] == ['obs/4']


def test_unsupported_markers_are_skipped_and_reported(classes):
    m = classes[1]
    scene = MarkerScene(frame_id='world')
    result = scene.update(array(classes, marker(m, id=0, type=0), marker(m, id=1, scale=(0, 1, 1)),
                                marker(m, id=2, frame='map'), marker(m, id=3, action=7),
                                marker(m, id=4)))
    assert [p.name for p in result] == ['obs/4']
    assert len(scene.skipped) == 4
    joined = ' | '.join(scene.skipped)
    assert 'type ARROW is not an obstacle' in joined and 'scale must be positive' in joined
    assert "frame 'map'" in joined and 'unknown action 7' in joined


def test_degenerate_obstacles_are_skipped(classes):
    m = classes[1]
    scene = MarkerScene(frame_id='world')
    bad = [marker(m, id=0, scale=(-1, 1, 1)), marker(m, id=1, pos=(math.nan, 0, 0)),
           marker(m, id=2, pos=(1e30, 0, 0)), marker(m, id=3, quat=(0, 0, math.inf, 1)),
           marker(m, id=4, scale=(1e6, 1, 1)), marker(m, id=5, scale=(math.inf, 1, 1))]
    result = scene.update(array(classes, *bad, marker(m, id=6)))
    assert [p.name for p in result] == ['obs/6']
    assert len(scene.skipped) == len(bad)
    assert all(math.isfinite(v) for p in result for v in np.ravel(p.center))


def test_capsules_have_no_marker(classes):
    with pytest.raises(ValueError, match='capsule has no marker type'):
        markers_from_scene(Scene([Capsule([0, 0, 0], 0.2, 1.0)]), *classes)
