"""Replay a human bag and show it in RViz through robot_state_publisher.

    ros2 launch hmp_ros replay.launch.py bag:=/path/to/clip.mcap

robot_state_publisher takes the URDF as a parameter; the bag's own subject
URDF (on /human/robot_description) is used when ``urdf`` names a file
written from it, else the default adult of config/human.urdf.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    share = get_package_share_directory('hmp_ros')
    urdf_file = LaunchConfiguration('urdf').perform(context) or os.path.join(share, 'config', 'human.urdf')
    with open(urdf_file, 'r', encoding='utf-8') as handle:
        description = handle.read()
    return [
        Node(package='hmp_ros', executable='bag_player', name='hmp_bag_player',
             parameters=[{'bag': LaunchConfiguration('bag'),
                          'rate_scale': LaunchConfiguration('rate_scale'),
                          'loop': LaunchConfiguration('loop')}]),
        Node(package='robot_state_publisher', executable='robot_state_publisher',
             namespace='human', parameters=[{'robot_description': description}],
             remappings=[('joint_states', '/human/joint_states')]),
    ]


def generate_launch_description():
    share = get_package_share_directory('hmp_ros')
    return LaunchDescription([
        DeclareLaunchArgument('bag', default_value=os.path.join(share, 'bags', 'sample_synth.mcap'),
                              description='bag to replay (.mcap, .db3 or a rosbag2 directory)'),
        DeclareLaunchArgument('rate_scale', default_value='1.0', description='playback speed'),
        DeclareLaunchArgument('loop', default_value='true', description='start over at the end'),
        DeclareLaunchArgument('urdf', default_value='', description='human URDF file (default: config/human.urdf)'),
        OpaqueFunction(function=_nodes),
    ])
