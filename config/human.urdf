<?xml version="1.0"?>
<robot name="default_human">
  <material name="skin"><color rgba="0.85 0.65 0.5 1"/></material>
  <link name="world">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <link name="baseTransX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="baseTransX" type="prismatic">
    <parent link="world"/><child link="baseTransX_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="1000" velocity="100"/>
  </joint>
  <link name="baseTransY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="baseTransY" type="prismatic">
    <parent link="baseTransX_link"/><child link="baseTransY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="1000" velocity="100"/>
  </joint>
  <link name="baseTransZ_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="baseTransZ" type="prismatic">
    <parent link="baseTransY_link"/><child link="baseTransZ_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1000" upper="1000" effort="1000" velocity="100"/>
  </joint>
  <link name="baseRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="baseRotX" type="revolute">
    <parent link="baseTransZ_link"/><child link="baseRotX_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="baseRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="baseRotY" type="revolute">
    <parent link="baseRotX_link"/><child link="baseRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="base">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 0.037" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.074"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0.045 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.09"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="-0.045 0 0" rpy="0 1.5708 3.14159"/><geometry><cylinder radius="0.03" length="0.09"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="baseRotZ" type="revolute">
    <parent link="baseRotY_link"/><child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="pelvisRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="pelvisRotX" type="revolute">
    <parent link="base"/><child link="pelvisRotX_link"/>
    <origin xyz="0 0 0.074" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="pelvisRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="pelvisRotY" type="revolute">
    <parent link="pelvisRotX_link"/><child link="pelvisRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="pelvis">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 0.1005" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.201"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="pelvisRotZ" type="revolute">
    <parent link="pelvisRotY_link"/><child link="pelvis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="torsoRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="torsoRotX" type="revolute">
    <parent link="pelvis"/><child link="torsoRotX_link"/>
    <origin xyz="0 0 0.201" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="torsoRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="torsoRotY" type="revolute">
    <parent link="torsoRotX_link"/><child link="torsoRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="torso">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 0.117" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.234"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0.018 0 0.0915" rpy="0 0.194241 0"/><geometry><cylinder radius="0.03" length="0.186507"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="-0.018 0 0.0915" rpy="0 0.194241 3.14159"/><geometry><cylinder radius="0.03" length="0.186507"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="torsoRotZ" type="revolute">
    <parent link="torsoRotY_link"/><child link="torso"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="neckRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="neckRotX" type="revolute">
    <parent link="torso"/><child link="neckRotX_link"/>
    <origin xyz="0 0 0.234" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="neckRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="neckRotY" type="revolute">
    <parent link="neckRotX_link"/><child link="neckRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="neck">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 -0.009 0.07" rpy="0 0.12787 -1.5708"/><geometry><cylinder radius="0.03" length="0.141152"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="neckRotZ" type="revolute">
    <parent link="neckRotY_link"/><child link="neck"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="headRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="headRotX" type="revolute">
    <parent link="neck"/><child link="headRotX_link"/>
    <origin xyz="0 -0.018 0.14" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="headRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="headRotY" type="revolute">
    <parent link="headRotX_link"/><child link="headRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="head">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="headRotZ" type="revolute">
    <parent link="headRotY_link"/><child link="head"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="linnerShoulderRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="linnerShoulderRotX" type="revolute">
    <parent link="torso"/><child link="linnerShoulderRotX_link"/>
    <origin xyz="0.036 0 0.183" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="linnerShoulderRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="linnerShoulderRotY" type="revolute">
    <parent link="linnerShoulderRotX_link"/><child link="linnerShoulderRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="linnerShoulder">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0.0765 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.153"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="linnerShoulderRotZ" type="revolute">
    <parent link="linnerShoulderRotY_link"/><child link="linnerShoulder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lShoulderRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lShoulderRotX" type="revolute">
    <parent link="linnerShoulder"/><child link="lShoulderRotX_link"/>
    <origin xyz="0.153 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lShoulderRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lShoulderRotY" type="revolute">
    <parent link="lShoulderRotX_link"/><child link="lShoulderRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lShoulder">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0.1215 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.243"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lShoulderRotZ" type="revolute">
    <parent link="lShoulderRotY_link"/><child link="lShoulder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lElbowRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lElbowRotX" type="revolute">
    <parent link="lShoulder"/><child link="lElbowRotX_link"/>
    <origin xyz="0.243 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lElbowRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lElbowRotY" type="revolute">
    <parent link="lElbowRotX_link"/><child link="lElbowRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lElbow">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0.1295 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.259"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lElbowRotZ" type="revolute">
    <parent link="lElbowRotY_link"/><child link="lElbow"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lWristRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lWristRotX" type="revolute">
    <parent link="lElbow"/><child link="lWristRotX_link"/>
    <origin xyz="0.259 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lWristRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lWristRotY" type="revolute">
    <parent link="lWristRotX_link"/><child link="lWristRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lWrist">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lWristRotZ" type="revolute">
    <parent link="lWristRotY_link"/><child link="lWrist"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rinnerShoulderRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rinnerShoulderRotX" type="revolute">
    <parent link="torso"/><child link="rinnerShoulderRotX_link"/>
    <origin xyz="-0.036 0 0.183" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rinnerShoulderRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rinnerShoulderRotY" type="revolute">
    <parent link="rinnerShoulderRotX_link"/><child link="rinnerShoulderRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rinnerShoulder">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="-0.0765 0 0" rpy="0 1.5708 3.14159"/><geometry><cylinder radius="0.03" length="0.153"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rinnerShoulderRotZ" type="revolute">
    <parent link="rinnerShoulderRotY_link"/><child link="rinnerShoulder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rShoulderRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rShoulderRotX" type="revolute">
    <parent link="rinnerShoulder"/><child link="rShoulderRotX_link"/>
    <origin xyz="-0.153 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rShoulderRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rShoulderRotY" type="revolute">
    <parent link="rShoulderRotX_link"/><child link="rShoulderRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rShoulder">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="-0.1215 0 0" rpy="0 1.5708 3.14159"/><geometry><cylinder radius="0.03" length="0.243"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rShoulderRotZ" type="revolute">
    <parent link="rShoulderRotY_link"/><child link="rShoulder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rElbowRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rElbowRotX" type="revolute">
    <parent link="rShoulder"/><child link="rElbowRotX_link"/>
    <origin xyz="-0.243 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rElbowRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rElbowRotY" type="revolute">
    <parent link="rElbowRotX_link"/><child link="rElbowRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rElbow">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="-0.1295 0 0" rpy="0 1.5708 3.14159"/><geometry><cylinder radius="0.03" length="0.259"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rElbowRotZ" type="revolute">
    <parent link="rElbowRotY_link"/><child link="rElbow"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rWristRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rWristRotX" type="revolute">
    <parent link="rElbow"/><child link="rWristRotX_link"/>
    <origin xyz="-0.259 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rWristRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rWristRotY" type="revolute">
    <parent link="rWristRotX_link"/><child link="rWristRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rWrist">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rWristRotZ" type="revolute">
    <parent link="rWristRotY_link"/><child link="rWrist"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lHipRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lHipRotX" type="revolute">
    <parent link="base"/><child link="lHipRotX_link"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lHipRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lHipRotY" type="revolute">
    <parent link="lHipRotX_link"/><child link="lHipRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lHip">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 -0.1915" rpy="0 3.14159 0"/><geometry><cylinder radius="0.03" length="0.383"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lHipRotZ" type="revolute">
    <parent link="lHipRotY_link"/><child link="lHip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lKneeRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lKneeRotX" type="revolute">
    <parent link="lHip"/><child link="lKneeRotX_link"/>
    <origin xyz="0 0 -0.383" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lKneeRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lKneeRotY" type="revolute">
    <parent link="lKneeRotX_link"/><child link="lKneeRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lKnee">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 -0.175" rpy="0 3.14159 0"/><geometry><cylinder radius="0.03" length="0.35"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lKneeRotZ" type="revolute">
    <parent link="lKneeRotY_link"/><child link="lKnee"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lAnkleRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lAnkleRotX" type="revolute">
    <parent link="lKnee"/><child link="lAnkleRotX_link"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lAnkleRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lAnkleRotY" type="revolute">
    <parent link="lAnkleRotX_link"/><child link="lAnkleRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lAnkle">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 -0.068 -0.0295" rpy="0 1.98012 -1.5708"/><geometry><cylinder radius="0.03" length="0.148246"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lAnkleRotZ" type="revolute">
    <parent link="lAnkleRotY_link"/><child link="lAnkle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lToeRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lToeRotX" type="revolute">
    <parent link="lAnkle"/><child link="lToeRotX_link"/>
    <origin xyz="0 -0.136 -0.059" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lToeRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lToeRotY" type="revolute">
    <parent link="lToeRotX_link"/><child link="lToeRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="lToe">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="lToeRotZ" type="revolute">
    <parent link="lToeRotY_link"/><child link="lToe"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rHipRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rHipRotX" type="revolute">
    <parent link="base"/><child link="rHipRotX_link"/>
    <origin xyz="-0.09 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rHipRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rHipRotY" type="revolute">
    <parent link="rHipRotX_link"/><child link="rHipRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rHip">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 -0.1915" rpy="0 3.14159 0"/><geometry><cylinder radius="0.03" length="0.383"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rHipRotZ" type="revolute">
    <parent link="rHipRotY_link"/><child link="rHip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rKneeRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rKneeRotX" type="revolute">
    <parent link="rHip"/><child link="rKneeRotX_link"/>
    <origin xyz="0 0 -0.383" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rKneeRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rKneeRotY" type="revolute">
    <parent link="rKneeRotX_link"/><child link="rKneeRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rKnee">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 0 -0.175" rpy="0 3.14159 0"/><geometry><cylinder radius="0.03" length="0.35"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rKneeRotZ" type="revolute">
    <parent link="rKneeRotY_link"/><child link="rKnee"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rAnkleRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rAnkleRotX" type="revolute">
    <parent link="rKnee"/><child link="rAnkleRotX_link"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rAnkleRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rAnkleRotY" type="revolute">
    <parent link="rAnkleRotX_link"/><child link="rAnkleRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rAnkle">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <visual><origin xyz="0 -0.068 -0.0295" rpy="0 1.98012 -1.5708"/><geometry><cylinder radius="0.03" length="0.148246"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rAnkleRotZ" type="revolute">
    <parent link="rAnkleRotY_link"/><child link="rAnkle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rToeRotX_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rToeRotX" type="revolute">
    <parent link="rAnkle"/><child link="rToeRotX_link"/>
    <origin xyz="0 -0.136 -0.059" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rToeRotY_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rToeRotY" type="revolute">
    <parent link="rToeRotX_link"/><child link="rToeRotY_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
  <link name="rToe">
    <visual><geometry><sphere radius="0.045"/></geometry><material name="skin"/></visual>
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="rToeRotZ" type="revolute">
    <parent link="rToeRotY_link"/><child link="rToe"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="1000" velocity="100"/>
  </joint>
</robot>
