<?xml version="1.0"?>
<!-- layout_b: the usual ROS layout, bravo_description/{urdf,meshes,package.xml}. The mesh
     (Collada) resolves with no package path, by walking up from this file's folder to the
     folder named bravo_description. One revolute joint. -->
<robot name="layout_b">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.001667" ixy="0" ixz="0" iyy="0.001667" iyz="0" izz="0.001667"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="package://bravo_description/meshes/link.dae"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://bravo_description/meshes/link.dae"/>
      </geometry>
    </collision>
  </link>

  <link name="arm">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000075" ixy="0" ixz="0" iyy="0.0017" iyz="0" izz="0.0017"/>
    </inertial>
    <collision>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.2 0.03 0.03"/>
      </geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="5" velocity="2"/>
  </joint>
</robot>
