<?xml version="1.0"?>
<!-- Test package found only through a package path (layout_a/pkgs). -->
<package format="3">
  <name>acme_description</name>
  <version>0.0.1</version>
  <description>Test package found only through a package path (layout_a/pkgs).</description>
  <maintainer email="pathint@example.invalid">pathint developers</maintainer>
  <license>MIT OR Apache-2.0</license>
</package>
