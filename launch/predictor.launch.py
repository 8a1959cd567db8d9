"""Online human motion prediction and robot planning, optionally with RViz.

    ros2 launch hmp_ros predictor.launch.py
    ros2 launch hmp_ros predictor.launch.py rviz:=true optimise:=true odom:=/base/odom

Starts ``predictor_node`` (node ``hmp_predictor``) with every parameter of
the node as a launch argument of the same name. An empty argument leaves the
parameter at the node's own default; any other value is converted to the
parameter's type here (``10`` becomes 10.0 for a double parameter), so a
mistyped value fails at launch with the argument's name.

Topics: the skeleton input (``joint_states``, default /human/joint_states),
the robot's odometry (``odom``, default /odom) and the robot goal (``goal``,
default /robot/goal). RViz's "2D Goal Pose" tool publishes /goal_pose; the
RViz started here (``rviz:=true``, config/hmp.rviz) has that remapped onto
the goal topic. An RViz started elsewhere needs
``--ros-args -r /goal_pose:=/robot/goal``, or launch this with
``goal:=/goal_pose``.

``human_state_publisher:=true`` (the default when ``rviz:=true``) also starts
robot_state_publisher for the human (namespace ``human``, URDF ``urdf``,
default config/human.urdf), which RViz's human RobotModel needs for TF.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def _parse_argument(name, kind, text):
    """``text`` of launch argument ``name`` as a ``kind`` (str, int, float or bool) value."""
    if kind is str:
        return text
    if kind is bool:
        words = {'true': True, '1': True, 'false': False, '0': False}
        if text.strip().lower() not in words:
            raise ValueError(f'launch argument {name}:={text!r} must be true or false')
        return words[text.strip().lower()]
    try:
        value = kind(text.strip())
    except ValueError:
        raise ValueError(f'launch argument {name}:={text!r} must be '
                         f'{"an integer" if kind is int else "a number"}') from None
    if kind is float and value != value:
        raise ValueError(f'launch argument {name}:={text!r} must be a number')
    return value


def _typed(context, types):
    """The launch arguments named in ``types`` as typed parameters; empty ones are left out."""
    parameters = {}
    for name, kind in types.items():
        text = LaunchConfiguration(name).perform(context)
        if not text.strip():
            continue  # the node's default
        value = _parse_argument(name, kind, text)
        # ParameterValue keeps a string a string (launch_ros would read '10' as an int).
        parameters[name] = ParameterValue(value, value_type=str) if kind is str else value
    return parameters


def _predictor_parameters(context):
    return _typed(context, {
        'model_path': str,
        'horizon': int,
        'rate_hz': float,
        'optimise': bool,
        'goal_key_point': str,
        'config': str,
        'solve_time_budget': float,
        'device': str,
        'start': str,
        'fixed_frame': str,
        'plan_rate_hz': float,
        'plan_horizon': int,
        'robot_urdf': str,
        'robot_frame': str,
        'odom_timeout': float,
        'solver': str,
        'late_answers': str,
        'threads': int,
        'nice': int,
        'plan': bool,
    })


def _nodes(context):
    share = get_package_share_directory('hmp_ros')
    setting = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    goal = setting('goal')
    joint_states = setting('joint_states')
    nodes = [
        Node(package='hmp_ros', executable='predictor_node', name='hmp_predictor',
             output='screen',
             parameters=[_predictor_parameters(context)],
             remappings=[('/human/joint_states', joint_states),
                         ('/odom', setting('odom')),
                         ('/robot/goal', goal)]),
    ]
    if _parse_argument('human_state_publisher', bool, setting('human_state_publisher')):
        urdf_file = setting('urdf') or os.path.join(share, 'config', 'human.urdf')
        with open(urdf_file, 'r', encoding='utf-8') as handle:
            description = handle.read()
        nodes.append(Node(
            package='robot_state_publisher', executable='robot_state_publisher',
            namespace='human',
            parameters=[{'robot_description': ParameterValue(description, value_type=str)}],
            remappings=[('joint_states', joint_states)]))
    if _parse_argument('rviz', bool, setting('rviz')):
        rviz_config = setting('rviz_config') or os.path.join(share, 'config', 'hmp.rviz')
        nodes.append(Node(
            package='rviz2', executable='rviz2', name='rviz2', arguments=['-d', rviz_config],
            remappings=[('/goal_pose', goal)]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        # predictor_node parameters ('' = the node's default)
        DeclareLaunchArgument('model_path', default_value='',
                              description='motion network checkpoint (.safetensors); '
                                          'empty: the shipped model'),
        DeclareLaunchArgument('horizon', default_value='',
                              description='predicted human frames at the model rate; '
                                          'empty: the node default'),
        DeclareLaunchArgument('rate_hz', default_value='10.0',
                              description='human predictions per second'),
        DeclareLaunchArgument('optimise', default_value='false',
                              description='bend predictions toward /human/goal and away from '
                                          '/scene/obstacles'),
        DeclareLaunchArgument('goal_key_point', default_value='',
                              description='key point that /human/goal is for (default rWrist)'),
        DeclareLaunchArgument('config', default_value='',
                              description='optimisation settings (YAML); '
                                          'empty: config/optimization.yaml'),
        DeclareLaunchArgument('solve_time_budget', default_value='0.0',
                              description="seconds per solve; 0: the config's wall time"),
        DeclareLaunchArgument('device', default_value='',
                              description="torch device of the network (default 'cpu')"),
        DeclareLaunchArgument('start', default_value='',
                              description="how predictions start: 'history' (default) or "
                                          "'network' (the network's own first step)"),
        DeclareLaunchArgument('fixed_frame', default_value='',
                              description="frame of odometry, goals and plans (default 'world')"),
        DeclareLaunchArgument('plan_rate_hz', default_value='10.0',
                              description='robot plans per second'),
        DeclareLaunchArgument('plan_horizon', default_value='60',
                              description='planned robot frames'),
        DeclareLaunchArgument('robot_urdf', default_value='',
                              description='robot URDF file; empty: config/robot_mobile_base.urdf'),
        DeclareLaunchArgument('robot_frame', default_value='',
                              description="the robot's base frame; empty: the node default"),
        DeclareLaunchArgument('odom_timeout', default_value='0.5',
                              description='seconds without odometry before the robot is stopped'),
        DeclareLaunchArgument('late_answers', default_value='',
                              description="frames a cycle missed: 'continued' (default: the "
                                          "newest prediction's frames in their horizon) or "
                                          "'own_history'"),
        DeclareLaunchArgument('solver', default_value='',
                              description="planner solver: 'gauss_newton' or 'lbfgs'; "
                                          'empty: the node default'),
        DeclareLaunchArgument('threads', default_value='1',
                              description='torch threads of the node'),
        DeclareLaunchArgument('nice', default_value='-5',
                              description="niceness of the node's threads (below 0 needs root "
                                          'or CAP_SYS_NICE); 0: leave it alone'),
        DeclareLaunchArgument('plan', default_value='true',
                              description='plan the robot (false: predict the human only)'),
        # topics
        DeclareLaunchArgument('joint_states', default_value='/human/joint_states',
                              description='observed human state (sensor_msgs/JointState)'),
        DeclareLaunchArgument('odom', default_value='/odom',
                              description='robot odometry (nav_msgs/Odometry)'),
        DeclareLaunchArgument('goal', default_value='/robot/goal',
                              description='robot goal (geometry_msgs/PoseStamped)'),
        # visualisation
        DeclareLaunchArgument('rviz', default_value='false', description='start RViz'),
        DeclareLaunchArgument('rviz_config', default_value='',
                              description='RViz config; empty: config/hmp.rviz'),
        DeclareLaunchArgument('human_state_publisher', default_value=LaunchConfiguration('rviz'),
                              description='start robot_state_publisher for the human '
                                          '(default: when rviz is)'),
        DeclareLaunchArgument('urdf', default_value='',
                              description='human URDF for robot_state_publisher; '
                                          'empty: config/human.urdf'),
        OpaqueFunction(function=_nodes),
    ])
