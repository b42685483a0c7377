<?xml version="1.0"?>
<!-- Franka Emika Panda, written from its published modified-DH parameters (roboloop).
     Joint i origin: xyz = (a_i, -d_i sin(alpha_i), d_i cos(alpha_i)), rpy = (alpha_i, 0, 0),
     axis +Z: the chain RotX(alpha) TransX(a) TransZ(d) RotZ(q) of control/src/arm/kinematics.rs.
     Limits: Franka data sheet (position rad, velocity rad/s, effort N m).
     Geometry: one cylinder per link along the segment to the next joint (a sphere where that
     segment is empty); masses close to the Panda's, inertias of those solids. Not the real
     meshes: collision with the arm itself is disabled by the loader. -->
<robot name="panda">
  <link name="panda_link0">
    <inertial>
      <origin xyz="0 0 0.1665" rpy="0 0 0"/>
      <mass value="0.63"/>
      <inertia ixx="0.00638867" ixy="0" ixz="0" iyy="0.00638867" iyz="0" izz="0.001134"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1665" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.333"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.1665" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.333"/></geometry>
    </collision>
  </link>
  <link name="panda_link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.97"/>
      <inertia ixx="0.0071568" ixy="0" ixz="0" iyy="0.0071568" iyz="0" izz="0.0071568"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <link name="panda_link2">
    <inertial>
      <origin xyz="0 -0.158 0" rpy="1.570796327 0 0"/>
      <mass value="0.646"/>
      <inertia ixx="0.00595698" ixy="0" ixz="0" iyy="0.00595698" iyz="0" izz="0.0011628"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.158 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.158 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
    </collision>
  </link>
  <link name="panda_link3">
    <inertial>
      <origin xyz="0.04125 0 0" rpy="0 1.570796327 0"/>
      <mass value="3.228"/>
      <inertia ixx="0.00427206" ixy="0" ixz="0" iyy="0.00427206" iyz="0" izz="0.00488235"/>
    </inertial>
    <visual>
      <origin xyz="0.04125 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.055" length="0.0825"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.04125 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.055" length="0.0825"/></geometry>
    </collision>
  </link>
  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.04125 0.192 0" rpy="-1.359169518 -1.570796327 0"/>
      <mass value="3.587"/>
      <inertia ixx="0.0488242" ixy="0" ixz="0" iyy="0.0488242" iyz="0" izz="0.00542534"/>
    </inertial>
    <visual>
      <origin xyz="-0.04125 0.192 0" rpy="-1.359169518 -1.570796327 0"/>
      <geometry><cylinder radius="0.055" length="0.392762333"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.04125 0.192 0" rpy="-1.359169518 -1.570796327 0"/>
      <geometry><cylinder radius="0.055" length="0.392762333"/></geometry>
    </collision>
  </link>
  <link name="panda_link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.226"/>
      <inertia ixx="0.001226" ixy="0" ixz="0" iyy="0.001226" iyz="0" izz="0.001226"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <link name="panda_link6">
    <inertial>
      <origin xyz="0.044 0 0" rpy="0 1.570796327 0"/>
      <mass value="1.666"/>
      <inertia ixx="0.00191854" ixy="0" ixz="0" iyy="0.00191854" iyz="0" izz="0.00168682"/>
    </inertial>
    <visual>
      <origin xyz="0.044 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.045" length="0.088"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.044 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.045" length="0.088"/></geometry>
    </collision>
  </link>
  <link name="panda_link7">
    <inertial>
      <origin xyz="0 0 0.0535" rpy="0 0 0"/>
      <mass value="0.735"/>
      <inertia ixx="0.000995251" ixy="0" ixz="0" iyy="0.000995251" iyz="0" izz="0.000588"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0535" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.107"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0535" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.107"/></geometry>
    </collision>
  </link>
  <link name="panda_link8">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
</robot>
