<?xml version="1.0"?>
<!-- Universal Robots UR10 (CB3), 6 DOF: base base_link, tip wrist_3_link. Kinematics: the
     default DH calibration (d1 0.1273, a2 -0.612, a3 -0.5723, d4 0.163941, d5 0.1157, d6 0.0922)
     arranged as ur_description's ur_macro.xacro does; masses, centres of mass, their frames and
     inertia tensors ("extracted from URSim") from UniversalRobots/Universal_Robots_ROS2_Description,
     config/ur10/physical_parameters.yaml (commit 3426d67483649aae5515acadce69bfe471f2c935).
     The base inertia is that file's 4 kg cylinder (r 0.075, l 0.038 m; the base does not move);
     effort and velocity limits from config/ur10/joint_limits.yaml. Checked number by number
     against ur_macro.xacro (commit e08e81aba13a27ab55d5bd20954583c291260822), the default
     kinematics (calib_17227329492635474227) and physical_parameters.yaml: the origins agree to
     the calibration file's rounding (2.4e-11 m, 2.1e-10 rad). Sources: docs/robots.md. -->
<robot name="ur10">
  <link name="base_link"/>
  <link name="base_link_inertia">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0061063308908" ixy="0" ixz="0" iyy="0.0061063308908" iyz="0" izz="0.01125"/>
    </inertial>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0.021 -0.027 0" rpy="1.5707963267948966 0 0"/>
      <mass value="7.1"/>
      <inertia ixx="0.03408" ixy="2e-05" ixz="-0.00425" iyy="0.03529" iyz="8e-05" izz="0.02156"/>
    </inertial>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.232 0 0.158" rpy="0 0 0"/>
      <mass value="12.7"/>
      <inertia ixx="0.02814" ixy="5e-05" ixz="-0.01561" iyy="0.77068" iyz="2e-05" izz="0.76943"/>
    </inertial>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.3323 0 0.068" rpy="0 0 0"/>
      <mass value="4.27"/>
      <inertia ixx="0.01014" ixy="8e-05" ixz="0.00916" iyy="0.30928" iyz="0.0" izz="0.30646"/>
    </inertial>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.018 0.007" rpy="1.5707963267948966 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00296" ixy="-1e-05" ixz="0.0" iyy="0.00222" iyz="-0.00024" izz="0.00258"/>
    </inertial>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.018 -0.007" rpy="-1.5707963267948966 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00296" ixy="-1e-05" ixz="0.0" iyy="0.00222" iyz="-0.00024" izz="0.00258"/>
    </inertial>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 -0.026" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.0004" ixy="0.0" ixz="0.0" iyy="0.00041" iyz="0.0" izz="0.00034"/>
    </inertial>
  </link>
  <joint name="base_link-base_link_inertia" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
    <parent link="base_link"/>
    <child link="base_link_inertia"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0 0 0.1273" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <parent link="base_link_inertia"/>
    <child link="shoulder_link"/>
    <limit effort="330" lower="-6.283185307179586" upper="6.283185307179586" velocity="2.0944"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <limit effort="330" lower="-6.283185307179586" upper="6.283185307179586" velocity="2.0944"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <origin xyz="-0.612 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <limit effort="150" lower="-3.141592653589793" upper="3.141592653589793" velocity="3.1416"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <origin xyz="-0.5723 0 0.163941" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <limit effort="56" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <origin xyz="0 -0.1157 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <limit effort="56" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <origin xyz="0 0.0922 0" rpy="1.5707963267948966 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <limit effort="56" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416"/>
  </joint>
</robot>
