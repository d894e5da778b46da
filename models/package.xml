<?xml version="1.0"?>
<package format="2">
  <name>vioquad_models</name>
  <version>0.1.0</version>
  <description>The vioquad_drake quadrotor, ground, landing pad and world assets. Nothing here is downloaded at run time.</description>
  <maintainer email="dev@vioquad.invalid">vioquad_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
