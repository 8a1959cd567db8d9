<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hmp_ros</name>
  <version>0.1.0</version>
  <description>Human full-body motion prediction (66-D MoGaze-style state) with ROS 2 nodes, bag tools and evaluation.</description>
  <maintainer email="maintainers@hmp-ros.invalid">hmp_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- launch/replay.launch.py -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- PyTorch: rosdistro's pip key. -->
  <exec_depend>python3-pytorch-pip</exec_depend>
  <!-- rosbags, python-fcl and safetensors have no rosdistro keys yet; these
       follow rosdep's "python3-<name>-pip" convention. Pass them to rosdep
       install's skip-keys option and install them with pip
       (scripts/setup_venv.sh does), or define them in a local rosdep
       source list. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-fcl-pip</exec_depend>
  <exec_depend>python3-safetensors-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
