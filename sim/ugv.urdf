<?xml version="1.0"?>
<!-- ma-slam differential-drive UGV: footprint radius 0.25 m, simple collision geometry.
     Base frame: on the ground, under the centre of the wheel axle, x forward.
     Wheels: radius 0.06 m, track 0.38 m; casters are frictionless spheres. -->
<robot name="maslam_ugv">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.13"/>
      <mass value="8.0"/>
      <inertia ixx="0.151667" ixy="0" ixz="0" iyy="0.151667" iyz="0" izz="0.25"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.13"/>
      <geometry><cylinder radius="0.25" length="0.2"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.13"/>
      <geometry><cylinder radius="0.25" length="0.2"/></geometry>
    </visual>
  </link>
  <link name="left_wheel">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.000517" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.000517"/>
    </inertial>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.06" length="0.04"/></geometry>
    </collision>
  </link>
  <link name="right_wheel">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.000517" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.000517"/>
    </inertial>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.06" length="0.04"/></geometry>
    </collision>
  </link>
  <link name="front_caster">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.000036" ixy="0" ixz="0" iyy="0.000036" iyz="0" izz="0.000036"/>
    </inertial>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <link name="rear_caster">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.000036" ixy="0" ixz="0" iyy="0.000036" iyz="0" izz="0.000036"/>
    </inertial>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.19 0.06"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.19 0.06"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="front_caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="front_caster"/>
    <origin xyz="0.18 0 0.032"/>
  </joint>
  <joint name="rear_caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rear_caster"/>
    <origin xyz="-0.18 0 0.032"/>
  </joint>
</robot>
