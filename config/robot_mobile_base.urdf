<?xml version="1.0"?>
<!-- Planar mobile base for the joint human-robot experiment.

     Configuration q = (x, y, yaw): two prismatic joints and a revolute yaw
     (revolute with wide limits rather than "continuous", so Pinocchio keeps
     nq == nv == 3 and a trajectory is a plain (T, 3) array).
     Frames: base_footprint on the floor under the centre, body at the centre
     of the cylindrical body (radius 0.3 m, 1.2 m tall), used for collisions. -->
<robot name="mobile_base">
  <link name="world"/>
  <link name="base_x_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <link name="base_y_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <link name="base_footprint">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <link name="body">
    <inertial>
      <mass value="40.0"/>
      <inertia ixx="5.7" ixy="0" ixz="0" iyy="5.7" iyz="0" izz="1.8"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.3" length="1.2"/></geometry>
    </visual>
    <collision>
      <geometry><cylinder radius="0.3" length="1.2"/></geometry>
    </collision>
  </link>

  <joint name="base_x" type="prismatic">
    <parent link="world"/>
    <child link="base_x_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="1000" velocity="1.5"/>
  </joint>
  <joint name="base_y" type="prismatic">
    <parent link="base_x_link"/>
    <child link="base_y_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-100" upper="100" effort="1000" velocity="1.5"/>
  </joint>
  <joint name="base_yaw" type="revolute">
    <parent link="base_y_link"/>
    <child link="base_footprint"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1000" upper="1000" effort="1000" velocity="2.0"/>
  </joint>
  <joint name="body_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="body"/>
    <origin xyz="0 0 0.6" rpy="0 0 0"/>
  </joint>
</robot>
