<?xml version="1.0"?>
<!-- arm7_description: the arm7 robot bundled with pathint (URDF and meshes). -->
<package format="3">
  <name>arm7_description</name>
  <version>0.1.0</version>
  <description>A 7-dof arm of Panda-like proportions: URDF and binary STL meshes, written by
    robots/tools/make_robots.py of the pathint crate.</description>
  <maintainer email="pathint@example.invalid">pathint developers</maintainer>
  <license>MIT OR Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
