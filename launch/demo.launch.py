"""Demo: a replayed human, the predictor and planner, and RViz.

    ros2 launch hmp_ros demo.launch.py
    ros2 launch hmp_ros demo.launch.py bag:=/path/to/clip.mcap optimise:=true

Starts the bag player (``bag``, ``rate_scale``, ``loop``, ``evaluate``:
the player scores what the predictor publishes, see hmp_ros.live_evaluation),
robot_state_publisher for the recorded subject (with the URDF the bag
carries on /human/robot_description, else config/human.urdf) and
predictor.launch.py (with RViz unless ``rviz:=false``). Every argument of
predictor.launch.py (the node's parameters, the topic names) can be given
here too. The robot needs odometry on ``odom`` and a goal: use RViz's
"2D Goal Pose".
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def _flag(name, text):
    words = {'true': True, '1': True, 'false': False, '0': False}
    if text.strip().lower() not in words:
        raise ValueError(f'launch argument {name}:={text!r} must be true or false')
    return words[text.strip().lower()]


def _bag_nodes(context):
    from hmp_ros.bag_io import read_human_bag  # reads (and checks) the bag at launch

    share = get_package_share_directory('hmp_ros')
    setting = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    bag = setting('bag')
    description = read_human_bag(bag).urdf
    if description is None:
        with open(os.path.join(share, 'config', 'human.urdf'), 'r', encoding='utf-8') as handle:
            description = handle.read()
    evaluate = _flag('evaluate', setting('evaluate'))
    # An evaluation reports when the bag ends: by default it plays once.
    loop = _flag('loop', setting('loop')) if setting('loop').strip() else not evaluate
    try:
        rate_scale = float(setting('rate_scale'))
    except ValueError:
        raise ValueError(f"launch argument rate_scale:={setting('rate_scale')!r} must be a "
                         'number') from None
    player_parameters = {'bag': ParameterValue(bag, value_type=str), 'rate_scale': rate_scale,
                         'loop': loop, 'evaluate': evaluate}
    return [
        Node(package='hmp_ros', executable='bag_player', name='hmp_bag_player',
             output='screen', parameters=[player_parameters],
             remappings=[('/human/joint_states', setting('joint_states'))]),
        # The same URDF the player publishes, so RViz's model and TF agree.
        Node(package='robot_state_publisher', executable='robot_state_publisher',
             namespace='human',
             parameters=[{'robot_description': ParameterValue(description, value_type=str)}],
             remappings=[('joint_states', setting('joint_states'))]),
    ]


def generate_launch_description():
    share = get_package_share_directory('hmp_ros')
    return LaunchDescription([
        DeclareLaunchArgument('bag',
                              default_value=os.path.join(share, 'bags', 'sample_synth.mcap'),
                              description='human bag to replay (.mcap, .db3 or a rosbag2 '
                                          'directory)'),
        DeclareLaunchArgument('rate_scale', default_value='1.0', description='playback speed'),
        DeclareLaunchArgument('loop', default_value='',
                              description='start over at the end; empty: unless evaluating'),
        DeclareLaunchArgument('evaluate', default_value='false',
                              description="the bag player scores the predictions and plans it "
                                          "hears against the bag's own future"),
        DeclareLaunchArgument('joint_states', default_value='/human/joint_states',
                              description='topic of the replayed human state'),
        DeclareLaunchArgument('rviz', default_value='true', description='start RViz'),
        OpaqueFunction(function=_bag_nodes),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'predictor.launch.py')),
            launch_arguments={'rviz': LaunchConfiguration('rviz'),
                              'human_state_publisher': 'false',
                              'joint_states': LaunchConfiguration('joint_states')}.items()),
    ])
