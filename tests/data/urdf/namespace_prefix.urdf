<?xml version="1.0"?>
<!-- namespace_prefix: a two-joint arm as exporters write it. It uses the drake: prefix
     (elements <drake:proximity_properties>, <drake:rotor_inertia>, <drake:gear_ratio>,
     <drake:collision_filter_group>, and an attribute drake:declare_convex) WITHOUT declaring
     xmlns:drake, so a strict namespace-aware XML parser rejects it ("unbound prefix"); a URDF
     loader must accept it and ignore what it does not know. It also carries <gazebo> and
     <transmission> blocks; the <joint name="joint1"> inside <transmission> is not a joint of
     the robot. dof = 2, links = 3. -->
<robot name="namespace_prefix">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.001667" ixy="0" ixz="0" iyy="0.001667" iyz="0" izz="0.001667"/>
    </inertial>
    <collision name="base_link_collision">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry>
        <box size="0.1 0.1 0.1"/>
      </geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="5.0e7"/>
        <drake:mu_dynamic value="0.5"/>
        <drake:mu_static value="0.6"/>
      </drake:proximity_properties>
    </collision>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.000267" ixy="0" ixz="0" iyy="0.007633" iyz="0" izz="0.007633"/>
    </inertial>
    <visual name="link1_visual">
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.3 0.04 0.04"/>
      </geometry>
    </visual>
    <collision name="link1_collision" drake:declare_convex="true">
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.3 0.04 0.04"/>
      </geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000133" ixy="0" ixz="0" iyy="0.001733" iyz="0" izz="0.001733"/>
    </inertial>
    <collision name="link2_collision">
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.2 0.04 0.04"/>
      </geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="20" velocity="3"/>
    <dynamics damping="0.0" friction="0.0"/>
    <drake:rotor_inertia value="0.0001"/>
    <drake:gear_ratio value="100.0"/>
  </joint>

  <joint name="joint2" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="20" velocity="3"/>
  </joint>

  <drake:collision_filter_group name="arm">
    <drake:member link="link1"/>
    <drake:member link="link2"/>
    <drake:ignored_collision_filter_group name="arm"/>
  </drake:collision_filter_group>

  <gazebo reference="link1">
    <material>Gazebo/Orange</material>
    <mu1>0.5</mu1>
    <mu2>0.5</mu2>
  </gazebo>

  <gazebo>
    <plugin name="gazebo_ros_control" filename="libgazebo_ros_control.so">
      <robotNamespace>/namespace_prefix</robotNamespace>
    </plugin>
  </gazebo>

  <transmission name="joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint1_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>100</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
