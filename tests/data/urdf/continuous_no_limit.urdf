<?xml version="1.0"?>
<!-- continuous_no_limit: a chassis with two wheels on continuous joints.
     left_wheel_joint has no <limit> tag at all (valid for continuous joints).
     right_wheel_joint has a <limit> with effort and velocity, and also lower/upper, which a
     continuous joint must ignore: the wheel turns without bound. dof = 2. -->
<robot name="continuous_no_limit">
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.005417" ixy="0" ixz="0" iyy="0.016667" iyz="0" izz="0.01875"/>
    </inertial>
    <collision>
      <geometry>
        <box size="0.3 0.15 0.1"/>
      </geometry>
    </collision>
  </link>

  <link name="left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00021" ixy="0" ixz="0" iyy="0.00021" iyz="0" izz="0.000375"/>
    </inertial>
    <collision>
      <!-- the cylinder's axis is z; the joint axis is the wheel frame's z as well -->
      <geometry>
        <cylinder radius="0.05" length="0.03"/>
      </geometry>
    </collision>
  </link>

  <link name="right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00021" ixy="0" ixz="0" iyy="0.00021" iyz="0" izz="0.000375"/>
    </inertial>
    <collision>
      <geometry>
        <cylinder radius="0.05" length="0.03"/>
      </geometry>
    </collision>
  </link>

  <joint name="left_wheel_joint" type="continuous">
    <origin xyz="0 0.1 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="chassis"/>
    <child link="left_wheel"/>
    <axis xyz="0 0 1"/>
  </joint>

  <joint name="right_wheel_joint" type="continuous">
    <origin xyz="0 -0.1 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="chassis"/>
    <child link="right_wheel"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="5" velocity="10"/>
  </joint>
</robot>
