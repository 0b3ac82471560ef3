<?xml version="1.0"?>
<!-- relative_mesh: a plain relative mesh filename, meshes/part.stl, resolved against the
     folder of this URDF. The mesh is an ASCII STL tetrahedron (the other test STLs are
     binary). One revolute joint. -->
<robot name="relative_mesh">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.001667" ixy="0" ixz="0" iyy="0.001667" iyz="0" izz="0.001667"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry>
        <box size="0.1 0.1 0.1"/>
      </geometry>
    </collision>
  </link>

  <link name="part">
    <inertial>
      <origin xyz="0.025 0.025 0.025" rpy="0 0 0"/>
      <mass value="0.2"/>
      <!-- solid tetrahedron, legs 0.1 m: not diagonal in the link frame -->
      <inertia ixx="0.00015" ixy="0.000025" ixz="0.000025" iyy="0.00015" iyz="0.000025" izz="0.00015"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="meshes/part.stl"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="meshes/part.stl"/>
      </geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="part"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="5" velocity="2"/>
  </joint>
</robot>
