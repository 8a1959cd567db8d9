"""Conversions between ROS messages and numpy arrays.

Duck-typed: works with rclpy's generated message classes and with rosbags'
typestore dataclasses alike, so nothing here imports rclpy (the core package
and offline tools use rosbags only).
"""

from msg_adapters.joint_state import array_to_joint_state, joint_state_to_array
from msg_adapters.time import ns_to_stamp_fields, stamp_to_ns

__all__ = [
    'array_to_joint_state',
    'joint_state_to_array',
    'ns_to_stamp_fields',
    'stamp_to_ns',
]
