"""A planned robot base motion as a ``visualization_msgs/MarkerArray``.

The array replaces the previous plan in RViz: it starts with a DELETEALL of
its namespace, then draws on the ground plane (the z of the positions is not
used):

* a LINE_STRIP through every position (only for two poses or more),
* a flat CYLINDER footprint (diameter ``2 * radius``, 5 cm high, standing on
  z = 0) every ``every`` poses and always at the last pose,
* an ARROW per footprint, from its centre to its rim, along the yaw.

Marker ids depend only on the pose index, so the same pose always has the
same marker: DELETEALL is id 0, the line id 1, the footprint of pose ``k``
id ``2 + 2k`` and its arrow ``3 + 2k``. Lifetimes are 0 (forever): the next
array's DELETEALL removes them. With ``stop=True`` (a plan that brings the
robot to a halt) everything is red.

Works with rclpy's classes and rosbags' typestore classes; the Marker
constants are read from the Marker class. A rosbags MarkerArray needs its
Marker class passed as ``marker_cls``
(``typestore.types['visualization_msgs/msg/Marker']``): rosbags files the
Marker that MarkerArray names under the oldest distribution, whose fields
differ from Jazzy's.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from msg_adapters.construct import is_rosbags_class, make_message
from msg_adapters.path import sequence_element_class
from msg_adapters.robot import yaw_to_quaternion
from msg_adapters.time import ns_to_stamp_fields

FOOTPRINT_HEIGHT = 0.05  # m, the cylinder stands on the ground
LINE_WIDTH = 0.02  # m
LINE_ID = 1
STOP_RGB = (0.9, 0.1, 0.1)


def footprint_id(pose_index: int) -> int:
    """Marker id of the CYLINDER drawn at pose ``pose_index``."""
    return 2 + 2 * pose_index


def arrow_id(pose_index: int) -> int:
    """Marker id of the ARROW drawn at pose ``pose_index``."""
    return 3 + 2 * pose_index


def drawn_indices(n: int, every: int) -> List[int]:
    """Poses that get a footprint: every ``every``-th one and the last."""
    indices = list(range(0, n, every))
    if n and indices[-1] != n - 1:
        indices.append(n - 1)
    return indices


def _field_names(msg_cls: type) -> set:
    if is_rosbags_class(msg_cls):
        return {f.name for f in dataclasses.fields(msg_cls)
                if not str(f.type).startswith('ClassVar')}
    return set(msg_cls.get_fields_and_field_types())


def _unused_fields(marker_cls: type) -> Dict[str, Any]:
    """Empty values for the Marker fields these markers do not use (rosbags
    classes need every field; only the fields of this distribution's Marker)."""
    empty_header = {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''}
    candidates = {
        'lifetime': {'sec': 0, 'nanosec': 0},
        'frame_locked': False,
        'points': [],
        'colors': [],
        'text': '',
        'mesh_resource': '',
        'mesh_use_embedded_materials': False,
        'texture_resource': '',
        'texture': {'header': empty_header, 'format': '', 'data': np.zeros(0, dtype=np.uint8)},
        'uv_coordinates': [],
        'mesh_file': {'filename': '', 'data': np.zeros(0, dtype=np.uint8)},
    }
    names = _field_names(marker_cls)
    return {k: v for k, v in candidates.items() if k in names}


def _check_color(color: Sequence[float]) -> Dict[str, float]:
    values = [float(v) for v in color]
    if len(values) != 4 or not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values):
        raise ValueError(f'color must be 4 values (r, g, b, a) in [0, 1], got {tuple(color)!r}')
    return dict(zip('rgba', values))


def footprint_markers(
    marker_array_cls: type,
    stamp_ns: int,
    positions: Any,
    yaws: Any,
    radius: float,
    frame_id: str,
    ns: str = 'robot_plan',
    every: int = 5,
    color: Sequence[float] = (0.1, 0.6, 1.0, 0.5),
    stop: bool = False,
    marker_cls: Optional[type] = None,
) -> Any:
    """A ``marker_array_cls`` drawing the planned poses (see the module doc).

    ``positions`` (N, 3) or (N, 2), ``yaws`` (N,); N = 0 gives only the
    DELETEALL (it clears a withdrawn plan). Raises ``ValueError`` for
    inconsistent shapes, non-finite values, a radius that is not positive,
    ``every < 1``, an empty ``frame_id`` or a colour outside [0, 1].
    """
    if marker_cls is None:
        if is_rosbags_class(marker_array_cls):
            raise TypeError('rosbags MarkerArray: pass marker_cls='
                            "typestore.types['visualization_msgs/msg/Marker'] (the array class "
                            "does not say which distribution's Marker to build)")
        marker_cls = sequence_element_class(marker_array_cls, 'markers')
    if not isinstance(frame_id, str) or not frame_id:
        raise ValueError(f'frame_id must be a non-empty frame name, got {frame_id!r}')
    radius = float(radius)
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f'radius must be positive, got {radius}')
    if isinstance(every, bool) or int(every) != every or every < 1:
        raise ValueError(f'every must be an integer >= 1, got {every!r}')
    xy = np.asarray(positions, dtype=np.float64)
    if xy.ndim == 2 and xy.shape[0] == 0:
        xy = xy.reshape(0, 2)
    if xy.ndim != 2 or xy.shape[1] not in (2, 3):
        raise ValueError(f'positions must have shape (N, 3) or (N, 2), got {xy.shape}')
    n = xy.shape[0]
    headings = np.asarray(yaws, dtype=np.float64)
    if headings.shape != (n,):
        raise ValueError(f'yaws must have shape ({n},), got {headings.shape}')
    if not (np.isfinite(xy).all() and np.isfinite(headings).all()):
        raise ValueError('positions and yaws must be finite')
    rgba = _check_color(color)
    if stop:
        rgba = dict(zip('rgb', STOP_RGB), a=rgba['a'])
    header = {'stamp': ns_to_stamp_fields(stamp_ns), 'frame_id': frame_id}
    identity = {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}

    def marker(marker_id: int, kind: int, action: int, position=(0.0, 0.0, 0.0),
               orientation=identity, scale=(1.0, 1.0, 1.0), **extra: Any) -> Any:
        fields = _unused_fields(marker_cls)  # fresh lists and arrays per marker
        fields.update({
            'header': header, 'ns': ns, 'id': marker_id, 'type': kind, 'action': action,
            'pose': {'position': dict(zip('xyz', (float(v) for v in position))),
                     'orientation': orientation},
            'scale': dict(zip('xyz', (float(v) for v in scale))),
            'color': rgba,
        })
        fields.update(extra)
        return make_message(marker_cls, fields)

    add = int(marker_cls.ADD)
    markers = [marker(0, int(marker_cls.ARROW), int(marker_cls.DELETEALL))]
    if n >= 2:
        point_cls = sequence_element_class(marker_cls, 'points')
        top = FOOTPRINT_HEIGHT
        points = [make_message(point_cls, {'x': float(x), 'y': float(y), 'z': top})
                  for x, y in xy[:, :2].tolist()]
        markers.append(marker(LINE_ID, int(marker_cls.LINE_STRIP), add,
                              scale=(LINE_WIDTH, 0.0, 0.0), points=points))
    for k in drawn_indices(n, int(every)):
        x, y = (float(v) for v in xy[k, :2])
        qx, qy, qz, qw = yaw_to_quaternion(headings[k])
        markers.append(marker(footprint_id(k), int(marker_cls.CYLINDER), add,
                              position=(x, y, FOOTPRINT_HEIGHT / 2),
                              scale=(2 * radius, 2 * radius, FOOTPRINT_HEIGHT)))
        # Arrow: length = radius (centre to rim), shaft and head scale with it.
        markers.append(marker(arrow_id(k), int(marker_cls.ARROW), add,
                              position=(x, y, FOOTPRINT_HEIGHT + 0.005),
                              orientation={'x': qx, 'y': qy, 'z': qz, 'w': qw},
                              scale=(radius, 0.2 * radius, 0.4 * radius)))
    return make_message(marker_array_cls, {'markers': markers})
