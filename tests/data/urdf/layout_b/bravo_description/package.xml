<?xml version="1.0"?>
<!-- Test package found by walking up from its urdf/ folder. -->
<package format="3">
  <name>bravo_description</name>
  <version>0.0.1</version>
  <description>Test package found by walking up from its urdf/ folder.</description>
  <maintainer email="pathint@example.invalid">pathint developers</maintainer>
  <license>MIT OR Apache-2.0</license>
</package>
