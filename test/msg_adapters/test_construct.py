import pytest
from rosbags.typesys import Stores, get_typestore

from msg_adapters.construct import make_message

TYPES = get_typestore(Stores.ROS2_JAZZY).types


def test_rosbags_messages_with_constants_need_only_their_real_fields():
    marker_cls = TYPES['visualization_msgs/msg/Marker']
    point = {'x': 0.0, 'y': 0.0, 'z': 0.0}
    fields = {
        'header': {'stamp': {'sec': 1, 'nanosec': 2}, 'frame_id': 'world'},
        'ns': 'scene', 'id': 3, 'type': marker_cls.SPHERE, 'action': marker_cls.ADD,
        'pose': {'position': point, 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
        'scale': {'x': 0.2, 'y': 0.2, 'z': 0.2},
        'color': {'r': 1.0, 'g': 0.0, 'b': 0.0, 'a': 1.0},
        'lifetime': {'sec': 0, 'nanosec': 0}, 'frame_locked': False, 'points': [],
        'colors': [], 'texture_resource': '',
        'texture': TYPES['sensor_msgs/msg/CompressedImage'](
            TYPES['std_msgs/msg/Header'](TYPES['builtin_interfaces/msg/Time'](0, 0), ''), '', []),
        'uv_coordinates': [], 'text': '', 'mesh_resource': '',
        'mesh_file': TYPES['visualization_msgs/msg/MeshFile']('', []),
        'mesh_use_embedded_materials': False,
    }
    marker = make_message(marker_cls, fields)
    assert marker.type == marker_cls.SPHERE and marker.header.frame_id == 'world'
    assert marker.ARROW == 0                                   # constants untouched
    with pytest.raises(TypeError, match="missing \\['ns'\\]"):
        make_message(marker_cls, {k: v for k, v in fields.items() if k != 'ns'})
