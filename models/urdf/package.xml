<?xml version="1.0"?>
<package format="2">
  <name>iras_drake_models</name>
  <version>0.1.0</version>
  <description>Models of the IRAS robotic surgical trainer and the virtual patient.</description>
  <maintainer email="maintainers@iras-drake.invalid">iras-drake maintainers</maintainer>
  <license>BSD-3-Clause</license>
</package>
