<?xml version="1.0"?>
<!-- mimic: a gripper-like robot. One actuated revolute wrist joint and a prismatic finger
     pair in which finger_joint2 mimics finger_joint1 (multiplier 1, offset 0), as in the
     Panda hand. The follower is not a degree of freedom: dof = 2 (wrist_joint, finger_joint1).
     Primitives only. -->
<robot name="mimic_gripper">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.000833" ixy="0" ixz="0" iyy="0.000833" iyz="0" izz="0.001250"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="0.05"/>
      </geometry>
    </collision>
  </link>

  <link name="palm">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000483" ixy="0" ixz="0" iyy="0.000171" iyz="0" izz="0.000521"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry>
        <box size="0.05 0.1 0.04"/>
      </geometry>
    </collision>
  </link>

  <link name="left_finger">
    <inertial>
      <origin xyz="0 0.01 0.025" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.0000121" ixy="0" ixz="0" iyy="0.0000121" iyz="0" izz="0.0000033"/>
    </inertial>
    <collision>
      <origin xyz="0 0.01 0.025" rpy="0 0 0"/>
      <geometry>
        <box size="0.02 0.02 0.05"/>
      </geometry>
    </collision>
  </link>

  <link name="right_finger">
    <inertial>
      <origin xyz="0 -0.01 0.025" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.0000121" ixy="0" ixz="0" iyy="0.0000121" iyz="0" izz="0.0000033"/>
    </inertial>
    <collision>
      <origin xyz="0 -0.01 0.025" rpy="0 0 0"/>
      <geometry>
        <box size="0.02 0.02 0.05"/>
      </geometry>
    </collision>
  </link>

  <joint name="wrist_joint" type="revolute">
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="palm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/>
  </joint>

  <joint name="finger_joint1" type="prismatic">
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <parent link="palm"/>
    <child link="left_finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>

  <joint name="finger_joint2" type="prismatic">
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <parent link="palm"/>
    <child link="right_finger"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_joint1" multiplier="1" offset="0"/>
  </joint>
</robot>
