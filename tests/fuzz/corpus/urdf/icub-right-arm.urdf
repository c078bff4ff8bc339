<?xml version="1.0"?>
<!-- iCub right arm: 3-DOF shoulder (pitch, roll, yaw) and 1-DOF elbow; torso and wrist fixed
     at 0. Base root_link (z up), tip r_hand; the 6-axis F/T sensor is the frame of r_upper_arm
     (joint r_arm_ft_sensor). Kinematic and inertial values copied from robotology/icub-models,
     iCub/robots/iCubGazeboV2_5/model.urdf (commit 118ca2347320a66667a2a3c4beee024a52f0741b);
     only the links from root_link to r_hand are kept, visuals and skin frames dropped.
     Source and licence: docs/robots.md. -->
<robot name="icub-right-arm">
  <link name="root_link">
    <inertial>
      <origin xyz="0.02488209999999999 0.00010394699999999017 -0.04408060000000001" rpy="1.5707963267948961 0 -1.5707963267948961"/>
      <mass value="5.09143"/>
      <inertia ixx="0.0139679" ixy="-5.93488e-06" ixz="-1.55458e-05" iyy="0.0202112" iyz="-0.00170968" izz="0.0249124"/>
    </inertial>
  </link>
  <link name="torso_1">
    <inertial>
      <origin xyz="0.027092135899999998 0.02914798 -0.00043979999999999714" rpy="0 0 0"/>
      <mass value="0.67144"/>
      <inertia ixx="0.00040911" ixy="-1.04522e-06" ixz="-1.02516e-06" iyy="0.000384141" iyz="6.50708e-06" izz="0.000299445"/>
    </inertial>
  </link>
  <joint name="torso_pitch" type="fixed">
    <origin xyz="0 0.027046299999999992 0" rpy="1.5707963267948961 0 -1.5707963267948961"/>
    <parent link="root_link"/>
    <child link="torso_1"/>
  </joint>
  <link name="torso_2">
    <inertial>
      <origin xyz="-0.00011350780926499999 0.036152500000000004 0.05709630000000001" rpy="0 0 0"/>
      <mass value="0.425685"/>
      <inertia ixx="0.000829234" ixy="2.37006e-08" ixz="9.25231e-08" iyy="0.000436517" iyz="-1.74814e-07" izz="0.000604802"/>
    </inertial>
  </link>
  <joint name="torso_roll" type="fixed">
    <origin xyz="0.027046299809264998 0.032 -0.05734460000000001" rpy="0 0 0"/>
    <parent link="torso_1"/>
    <child link="torso_2"/>
  </joint>
  <link name="chest">
    <inertial>
      <origin xyz="0.000188619190735 0.07309099999999999 -0.047238100000000005" rpy="0 0 0"/>
      <mass value="7.638"/>
      <inertia ixx="0.043032487861801666" ixy="2.9107538880437883e-05" ixz="0.00018198522994852988" iyy="0.04408357255482159" iyz="-0.0004291064091076428" izz="0.026056324991143805"/>
    </inertial>
  </link>
  <joint name="torso_yaw" type="fixed">
    <origin xyz="0 0.05 0.06284210000000001" rpy="0 0 0"/>
    <parent link="torso_2"/>
    <child link="chest"/>
  </joint>
  <link name="r_shoulder_1">
    <inertial>
      <origin xyz="-0.012265601413295815 3.200000000000425e-05 -0.003210642904490607" rpy="0 0 0"/>
      <mass value="0.114862"/>
      <inertia ixx="0.01" ixy="-1.65173e-08" ixz="-3.55626e-06" iyy="0.01" iyz="-6.13337e-08" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r_shoulder_pitch" type="revolute">
    <origin xyz="-0.12001599980926501 0.09280000000000001 0.007969299999999999" rpy="0 -0.523598883792035 3.141592653589793"/>
    <axis xyz="-0.965925926173269 0.0 0.25881927552505174"/>
    <parent link="chest"/>
    <child link="r_shoulder_1"/>
    <limit effort="50000" lower="-1.6667894356545847" upper="0.17453292519943295" velocity="50000"/>
  </joint>
  <link name="r_shoulder_2">
    <inertial>
      <origin xyz="-0.02141417094380993 0.0002717252725513569 -0.019440234453461283" rpy="0 0 0"/>
      <mass value="0.238162"/>
      <inertia ixx="0.01" ixy="-1.12091e-07" ixz="1.02574e-05" iyy="0.01" iyz="1.19785e-06" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r_shoulder_roll" type="revolute">
    <origin xyz="-0.007580465732273667 0 0.014210246363868029" rpy="-0.2705976115829964 -0.252680154648383 -1.5015568003498747"/>
    <axis xyz="-0.258819 9.361836320172563e-18 -0.965926"/>
    <parent link="r_shoulder_1"/>
    <child link="r_shoulder_2"/>
    <limit effort="50000" lower="0.0" upper="2.8064894372068823" velocity="50000"/>
  </joint>
  <link name="r_shoulder_3">
    <inertial>
      <origin xyz="-0.026762076687111974 -6.999999999979245e-06 0.014699920771321831" rpy="0 0 0"/>
      <mass value="0.35913"/>
      <inertia ixx="0.01" ixy="3.60361e-07" ixz="4.94445e-05" iyy="0.01" iyz="2.65919e-07" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r_shoulder_yaw" type="revolute">
    <origin xyz="-0.02534607132315006 2.3275042732029405e-07 -0.005387648064565612" rpy="-0.25268954617505757 0.008518618321396991 0.06703988914196844"/>
    <axis xyz="0.9659258438815126 -2.220446049250313e-16 -0.2588189794466167"/>
    <parent link="r_shoulder_2"/>
    <child link="r_shoulder_3"/>
    <limit effort="50000" lower="-0.6457718232379019" upper="1.3962634015954636" velocity="50000"/>
  </joint>
  <link name="r_upper_arm">
    <inertial>
      <origin xyz="-0.006087 0.0001260000000000011 0.029312099999999987" rpy="0 1.30899700696774 0"/>
      <mass value="0.745104"/>
      <inertia ixx="0.000509527" ixy="1.19292e-06" ixz="-1.17426e-05" iyy="0.000668487" iyz="1.13363e-06" izz="0.000599254"/>
    </inertial>
  </link>
  <joint name="r_arm_ft_sensor" type="fixed">
    <origin xyz="-0.05089730176650909 0 0.029167029620599215" rpy="0 -1.3089970069677397 0"/>
    <parent link="r_shoulder_3"/>
    <child link="r_upper_arm"/>
  </joint>
  <link name="r_elbow_1">
    <inertial>
      <origin xyz="-0.006739129328428656 0.018801899999999996 -0.004657692361536201" rpy="0 0 0"/>
      <mass value="0.267903"/>
      <inertia ixx="0.01" ixy="7.36974e-06" ixz="-1.04536e-05" iyy="0.01" iyz="3.92498e-06" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r_elbow" type="revolute">
    <origin xyz="0 -0.022499900000000003 0.07925999999999998" rpy="0 1.3089970069677397 0"/>
    <axis xyz="2.220446049250313e-16 1.0000000000000002 0.0"/>
    <parent link="r_upper_arm"/>
    <child link="r_elbow_1"/>
    <limit effort="50000" lower="0.2617993877991494" upper="1.8500490071139892" velocity="50000"/>
  </joint>
  <link name="r_forearm">
    <inertial>
      <origin xyz="-0.04043911338861204 -0.00032799999999999496 0.005327334483865201" rpy="0 0 0"/>
      <mass value="0.6347"/>
      <inertia ixx="0.000370044" ixy="-1.65419e-06" ixz="0.00010538" iyy="0.000672279" iyz="1.1456e-06" izz="0.000553637"/>
    </inertial>
  </link>
  <joint name="r_wrist_prosup" type="fixed">
    <origin xyz="-0.0384624299026574 0.022499900000000017 -0.0052231681940338075" rpy="0 0 0"/>
    <parent link="r_elbow_1"/>
    <child link="r_forearm"/>
  </joint>
  <link name="r_wrist_1">
    <inertial>
      <origin xyz="0.0009861019555474082 -0.0011759999999999826 0.004101327367239241" rpy="0 0 0"/>
      <mass value="0.0362615"/>
      <inertia ixx="0.01" ixy="-3.10462e-08" ixz="-9.44554e-07" iyy="0.01" iyz="-1.59685e-07" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r_wrist_pitch" type="fixed">
    <origin xyz="-0.1035052088730253 7.000000000020878e-06 0.02519770299355497" rpy="0 0 0"/>
    <parent link="r_forearm"/>
    <child link="r_wrist_1"/>
  </joint>
  <link name="r_hand">
    <inertial>
      <origin xyz="-0.0646681637170268 0.005600200000000041 0.022681294091780244" rpy="0 0 0"/>
      <mass value="0.248289"/>
      <inertia ixx="0.01" ixy="-2.3536e-06" ixz="3.61526e-05" iyy="0.01" iyz="2.07146e-05" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r_wrist_yaw" type="fixed">
    <origin xyz="0.0006341064996442103 -0.0194999 0.002366518317509704" rpy="0 0 0"/>
    <parent link="r_wrist_1"/>
    <child link="r_hand"/>
  </joint>
</robot>
