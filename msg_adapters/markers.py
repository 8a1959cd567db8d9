"""``visualization_msgs/MarkerArray`` <-> scene primitives.

Duck-typed on the message fields, so rclpy's generated classes and rosbags'
typestore classes both work; nothing here imports rclpy.

Reading: SPHERE, CUBE and CYLINDER markers become a :class:`Sphere`,
:class:`Box` and :class:`Cylinder` posed by ``pose`` (``scale`` is the full
size, as RViz draws it; a non-uniform sphere is bounded by its largest
diameter, an elliptic cylinder by its larger one, so the obstacle is never
smaller than what RViz shows). ADD/MODIFY insert or replace the marker
``(ns, id)``, DELETE removes it, DELETEALL removes the markers of its
namespace, or all of them when its ``ns`` is empty (as Marker.msg says). Other marker types are skipped and reported.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from hmp_ros.limits import MAX_BASE_POSITION
from hmp_ros.scene.primitives import Box, Cylinder, Primitive, Scene, Sphere, quaternion_to_matrix
from msg_adapters.time import ns_to_stamp_fields

# visualization_msgs/Marker constants (the same in every ROS 2 distribution).
CUBE, SPHERE, CYLINDER = 1, 2, 3
ADD, MODIFY, DELETE, DELETEALL = 0, 0, 2, 3
_TYPE_NAMES = {0: 'ARROW', 1: 'CUBE', 2: 'SPHERE', 3: 'CYLINDER', 4: 'LINE_STRIP', 5: 'LINE_LIST',
               6: 'CUBE_LIST', 7: 'SPHERE_LIST', 8: 'POINTS', 9: 'TEXT_VIEW_FACING',
               10: 'MESH_RESOURCE', 11: 'TRIANGLE_LIST', 12: 'ARROW_STRIP'}

MarkerKey = Tuple[str, int]


def marker_name(ns: str, marker_id: int) -> str:
    return f'{ns}/{marker_id}' if ns else str(marker_id)


def primitive_from_marker(marker: Any) -> Primitive:
    """The primitive of one SPHERE/CUBE/CYLINDER marker; ``ValueError`` otherwise."""
    kind = int(marker.type)
    name = marker_name(str(marker.ns), int(marker.id))
    p, o, s = marker.pose.position, marker.pose.orientation, marker.scale
    center = [float(p.x), float(p.y), float(p.z)]
    quat = [float(o.w), float(o.x), float(o.y), float(o.z)]
    # An all-zero quaternion (a default-constructed Pose) means "no rotation" in RViz.
    rotation = np.eye(3) if not any(quat) else quaternion_to_matrix(quat)
    scale = [float(s.x), float(s.y), float(s.z)]
    if not all(math.isfinite(v) and v > 0 for v in scale):
        raise ValueError(f'marker {name}: scale must be positive, got {scale}')
    if not all(math.isfinite(v) and abs(v) <= MAX_BASE_POSITION for v in center):
        raise ValueError(f'marker {name}: position must be finite and within '
                         f'{MAX_BASE_POSITION:g} m, got {center}')
    if not all(math.isfinite(v) for v in quat):
        raise ValueError(f'marker {name}: orientation must be finite, got {quat}')
    if any(v > MAX_BASE_POSITION for v in scale):
        raise ValueError(f'marker {name}: scale beyond {MAX_BASE_POSITION:g} m, got {scale}')
    if kind == SPHERE:
        return Sphere(center, max(scale) / 2, rotation, name)
    if kind == CUBE:
        return Box(center, scale, rotation, name)
    if kind == CYLINDER:
        return Cylinder(center, max(scale[0], scale[1]) / 2, scale[2], rotation, name)
    raise ValueError(f'marker {name}: type {_TYPE_NAMES.get(kind, kind)} is not an obstacle '
                     '(SPHERE, CUBE or CYLINDER)')


class MarkerScene:
    """A scene kept up to date from a stream of MarkerArray messages."""

    def __init__(self, frame_id: Optional[str] = None):
        self.frame_id = frame_id
        self._primitives: Dict[MarkerKey, Primitive] = {}
        self.skipped: List[str] = []  # why markers of the last update were ignored

    def update(self, marker_array: Any) -> Scene:
        """Apply every marker of the array in order; return the current scene."""
        self.skipped = []
        for marker in marker_array.markers:
            action = int(marker.action)
            key = (str(marker.ns), int(marker.id))
            if action == DELETEALL:
                if key[0]:
                    self._primitives = {k: v for k, v in self._primitives.items() if k[0] != key[0]}
                else:
                    self._primitives.clear()
            elif action == DELETE:
                self._primitives.pop(key, None)
            elif action == ADD:
                frame = str(marker.header.frame_id)
                if self.frame_id is not None and frame and frame != self.frame_id:
                    self.skipped.append(f'{marker_name(*key)}: frame {frame!r}, '
                                        f'scene is in {self.frame_id!r}')
                    continue
                try:
                    self._primitives[key] = primitive_from_marker(marker)
                except ValueError as exc:
                    self.skipped.append(str(exc))
            else:
                self.skipped.append(f'{marker_name(*key)}: unknown action {action}')
        return self.scene

    @property
    def scene(self) -> Scene:
        return Scene(list(self._primitives.values()), frame_id=self.frame_id or 'world')


def scene_from_markers(marker_array: Any, frame_id: Optional[str] = None) -> Scene:
    """A scene from one MarkerArray (actions applied in order from empty)."""
    return MarkerScene(frame_id).update(marker_array)


# ----------------------------------------------------------------- writing
def _is_rosbags(cls: type) -> bool:
    return dataclasses.is_dataclass(cls) and hasattr(cls, '__msgtype__')


def _rosbags_default(cls: type, overrides: Dict[str, Any]) -> Any:
    """A rosbags message with every field defaulted, then ``overrides`` (nested dicts ok)."""
    module = sys.modules.get(cls.__module__)
    kwargs = {}
    for f in dataclasses.fields(cls):
        annotation = str(f.type)
        if annotation.startswith('ClassVar') or f.name == '__msgtype__':
            continue  # message constants
        value = overrides.get(f.name, dataclasses.MISSING)
        if annotation.startswith('list['):
            default: Any = []
        elif 'ndarray' in annotation:
            default = np.zeros(0, dtype=np.uint8)
        elif annotation in ('str',):
            default = ''
        elif annotation in ('int',):
            default = 0
        elif annotation in ('float',):
            default = 0.0
        elif annotation in ('bool',):
            default = False
        else:
            nested = getattr(module, annotation, None)
            if not isinstance(nested, type):
                raise TypeError(f'cannot resolve field type {annotation!r} of {cls.__msgtype__}')
            default = _rosbags_default(nested, value if isinstance(value, dict) else {})
            if isinstance(value, dict):
                value = dataclasses.MISSING
        kwargs[f.name] = default if value is dataclasses.MISSING else value
    return cls(**kwargs)


def _rclpy_message(cls: type, overrides: Dict[str, Any]) -> Any:
    msg = cls()
    for name, value in overrides.items():
        if isinstance(value, dict):
            value = _rclpy_message(type(getattr(msg, name)), value)
        setattr(msg, name, value)
    return msg


def _message(cls: type, fields: Dict[str, Any]) -> Any:
    return _rosbags_default(cls, fields) if _is_rosbags(cls) else _rclpy_message(cls, fields)


def _marker_fields(primitive: Primitive, ns: str, marker_id: int, frame_id: str, stamp_ns: int,
                   color: Sequence[float]) -> Dict[str, Any]:
    if isinstance(primitive, Sphere):
        kind, scale = SPHERE, [2 * primitive.radius] * 3
    elif isinstance(primitive, Box):
        kind, scale = CUBE, [float(v) for v in primitive.size]
    elif isinstance(primitive, Cylinder):
        kind, scale = CYLINDER, [2 * primitive.radius, 2 * primitive.radius, primitive.length]
    else:
        raise ValueError(f'{primitive.name}: {primitive.kind} has no marker type '
                         '(SPHERE, CUBE or CYLINDER)')
    w, x, y, z = (float(v) for v in primitive.quaternion)
    c = [float(v) for v in primitive.center]
    return {
        'header': {'stamp': ns_to_stamp_fields(stamp_ns), 'frame_id': frame_id},
        'ns': ns, 'id': marker_id, 'type': kind, 'action': ADD,
        'pose': {'position': {'x': c[0], 'y': c[1], 'z': c[2]},
                 'orientation': {'x': x, 'y': y, 'z': z, 'w': w}},
        'scale': {'x': scale[0], 'y': scale[1], 'z': scale[2]},
        'color': dict(zip('rgba', (float(v) for v in color))),
    }


def markers_from_scene(scene: Scene, marker_array_cls: Optional[type] = None,
                       marker_cls: Optional[type] = None, ns: str = 'obstacles',
                       stamp_ns: int = 0, color: Sequence[float] = (0.8, 0.3, 0.1, 0.6),
                       clear: bool = True) -> Any:
    """A MarkerArray drawing the scene (capsules are not marker shapes: error).

    Message classes default to rclpy's ``visualization_msgs.msg`` (imported
    here, not at module level); pass rosbags' typestore classes to write bags.
    With ``clear`` a leading DELETEALL removes markers of an earlier scene.
    """
    if marker_array_cls is None or marker_cls is None:
        from visualization_msgs.msg import Marker, MarkerArray  # rclpy side, only when asked
        marker_array_cls = marker_array_cls or MarkerArray
        marker_cls = marker_cls or Marker
    markers = []
    if clear:
        markers.append(_message(marker_cls, {
            'header': {'stamp': ns_to_stamp_fields(stamp_ns), 'frame_id': scene.frame_id},
            'ns': ns, 'id': 0, 'action': DELETEALL}))
    for i, primitive in enumerate(scene):
        markers.append(_message(marker_cls, _marker_fields(primitive, ns, i, scene.frame_id,
                                                           stamp_ns, color)))
    return _message(marker_array_cls, {'markers': markers})
