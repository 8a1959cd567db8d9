"""Planned robot footprints as a MarkerArray, with rclpy's and rosbags' classes."""

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import Marker as RclpyMarker
from visualization_msgs.msg import MarkerArray as RclpyMarkerArray

from msg_adapters.footprint import arrow_id, drawn_indices, footprint_id, footprint_markers
from msg_adapters.markers import MarkerScene, scene_from_markers
from msg_adapters.robot import quaternion_to_yaw

STORE = get_typestore(Stores.ROS2_JAZZY)
ARRAY = 'visualization_msgs/msg/MarkerArray'
# visualization_msgs/Marker constants
ARROW, CYLINDER, LINE_STRIP, ADD, DELETEALL = 0, 3, 4, 0, 3
N = 12
POSITIONS = np.stack([np.linspace(0, 2.2, N), np.linspace(0, 1.1, N), np.full(N, 0.7)], axis=1)
YAWS = np.linspace(0.0, math.pi / 2, N)
STAMP = 1_700_000_000_250_000_000


@pytest.fixture(params=['rclpy', 'rosbags'])
def kind(request):
    return request.param


def build(kind, positions=POSITIONS, yaws=YAWS, **kwargs):
    kwargs.setdefault('radius', 0.3)
    kwargs.setdefault('frame_id', 'world')
    if kind == 'rclpy':
        return footprint_markers(RclpyMarkerArray, STAMP, positions, yaws, **kwargs)
    msg = footprint_markers(STORE.types[ARRAY], STAMP, positions, yaws,
                            marker_cls=STORE.types['visualization_msgs/msg/Marker'], **kwargs)
    return STORE.deserialize_cdr(STORE.serialize_cdr(msg, ARRAY), ARRAY)  # well formed


def by_type(msg, marker_type):
    return [m for m in msg.markers if m.type == marker_type and m.action == ADD]


def test_layout(kind):
    msg = build(kind)
    first = msg.markers[0]
    assert first.action == DELETEALL and first.ns == 'robot_plan'
    assert all(m.ns == 'robot_plan' for m in msg.markers)
    # every 5th pose plus the last: 0, 5, 10, 11
    assert drawn_indices(N, 5) == [0, 5, 10, 11]
    cylinders, arrows = by_type(msg, CYLINDER), by_type(msg, ARROW)
    assert [m.id for m in cylinders] == [footprint_id(k) for k in (0, 5, 10, 11)]
    assert [m.id for m in arrows] == [arrow_id(k) for k in (0, 5, 10, 11)]
    assert len(by_type(msg, LINE_STRIP)) == 1
    assert len(msg.markers) == 1 + 1 + 4 + 4
    ids = [m.id for m in msg.markers]
    assert len(set(ids)) == len(ids)
    for m in msg.markers:
        assert m.header.frame_id == 'world'
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
        assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)


def test_footprint_cylinders(kind):
    msg = build(kind, radius=0.35)
    for k, m in zip((0, 5, 10, 11), by_type(msg, CYLINDER)):
        assert (m.scale.x, m.scale.y, m.scale.z) == pytest.approx((0.7, 0.7, 0.05))
        assert (m.pose.position.x, m.pose.position.y) == (POSITIONS[k, 0], POSITIONS[k, 1])
        assert m.pose.position.z == pytest.approx(0.025)
        assert m.pose.orientation.w == 1.0
        assert (m.color.r, m.color.g, m.color.b, m.color.a) == pytest.approx((0.1, 0.6, 1.0, 0.5))


def test_arrows_show_the_yaw(kind):
    msg = build(kind, radius=0.4)
    for k, m in zip((0, 5, 10, 11), by_type(msg, ARROW)):
        o = m.pose.orientation
        assert quaternion_to_yaw(o.x, o.y, o.z, o.w) == pytest.approx(YAWS[k])
        assert m.scale.x == pytest.approx(0.4)  # centre to rim
        assert (m.pose.position.x, m.pose.position.y) == (POSITIONS[k, 0], POSITIONS[k, 1])
    last = by_type(msg, ARROW)[-1].pose.orientation
    np.testing.assert_allclose([last.z, last.w], [math.sqrt(0.5), math.sqrt(0.5)])  # faces +y


def test_line_strip_runs_through_every_position(kind):
    line = by_type(build(kind), LINE_STRIP)[0]
    points = np.array([[p.x, p.y] for p in line.points])
    np.testing.assert_array_equal(points, POSITIONS[:, :2])
    assert line.scale.x > 0


def test_stop_plan_is_red(kind):
    for m in build(kind, stop=True, color=(0.0, 1.0, 0.0, 0.8)).markers[1:]:
        assert m.color.r > 0.8 and m.color.g < 0.2 and m.color.b < 0.2
        assert m.color.a == pytest.approx(0.8)
    for m in build(kind, color=(0.0, 1.0, 0.0, 0.8)).markers[1:]:
        assert (m.color.r, m.color.g) == (0.0, 1.0)


def test_ids_are_stable_across_plans(kind):
    long = {m.id: m.type for m in build(kind).markers}
    short = {m.id: m.type for m in build(kind, positions=POSITIONS[:8], yaws=YAWS[:8]).markers}
    assert sorted(short) == [0, 1, footprint_id(0), arrow_id(0), footprint_id(5), arrow_id(5),
                             footprint_id(7), arrow_id(7)]
    for marker_id in (footprint_id(0), arrow_id(0), footprint_id(5), arrow_id(5)):
        assert long[marker_id] == short[marker_id]


def test_every_one_draws_every_pose_and_planar_positions(kind):
    msg = build(kind, positions=POSITIONS[:3, :2], yaws=YAWS[:3], every=1, ns='plan')
    assert [m.id for m in by_type(msg, CYLINDER)] == [2, 4, 6]
    assert all(m.ns == 'plan' for m in msg.markers)


def test_single_pose_has_no_line_and_empty_plan_only_clears(kind):
    single = build(kind, positions=POSITIONS[:1], yaws=YAWS[:1])
    assert [(m.type, m.action) for m in single.markers] == [(ARROW, DELETEALL), (CYLINDER, ADD),
                                                            (ARROW, ADD)]
    empty = build(kind, positions=np.zeros((0, 3)), yaws=np.zeros(0))
    assert [m.action for m in empty.markers] == [DELETEALL]


def test_a_new_plan_replaces_the_old_one_in_a_marker_scene(kind):
    # The footprints are cylinders, so MarkerScene (which applies DELETEALL
    # like RViz) sees exactly the current plan's footprints.
    scene = MarkerScene('world')
    scene.update(build(kind))
    assert len(scene.scene) == 4
    scene.update(build(kind, positions=POSITIONS[:3], yaws=YAWS[:3]))
    assert sorted(p.name for p in scene.scene) == ['robot_plan/2', 'robot_plan/6']
    cylinder = scene_from_markers(build(kind, radius=0.25))
    assert [round(p.radius, 12) for p in cylinder] == [0.25] * 4


@pytest.mark.parametrize('kwargs, match', [
    ({'radius': 0.0}, 'radius must be positive'),
    ({'radius': math.nan}, 'radius must be positive'),
    ({'every': 0}, 'every must be an integer >= 1'),
    ({'every': 2.5}, 'every must be an integer >= 1'),
    ({'frame_id': ''}, 'frame_id'),
    ({'color': (1.0, 0.0, 0.0)}, 'color must be 4 values'),
    ({'color': (1.5, 0.0, 0.0, 1.0)}, 'color must be 4 values'),
    ({'yaws': YAWS[:-1]}, r'yaws must have shape \(12,\)'),
    ({'positions': POSITIONS[:, :1]}, 'positions must have shape'),
    ({'positions': np.where(np.eye(N, 3, dtype=bool), np.nan, POSITIONS)}, 'finite'),
    ({'yaws': np.full(N, np.inf)}, 'finite'),
])
def test_bad_arguments(kind, kwargs, match):
    with pytest.raises(ValueError, match=match):
        build(kind, **kwargs)


def test_rosbags_array_needs_its_marker_class():
    with pytest.raises(TypeError, match='marker_cls'):
        footprint_markers(STORE.types[ARRAY], STAMP, POSITIONS, YAWS, 0.3, 'world')


def test_rclpy_marker_class_is_found_from_the_array():
    msg = footprint_markers(RclpyMarkerArray, STAMP, POSITIONS, YAWS, 0.3, 'world')
    assert all(isinstance(m, RclpyMarker) for m in msg.markers)
