<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cnc_core</name>
  <version>0.1.0</version>
  <description>Foundation of the CNC feed-drive emulator, no rclpy: the configuration and parameter schema, tick and stamp arithmetic, the program plan, Eq. 32 friction, DAC and encoder.</description>
  <maintainer email="maintainers@cnc-feed-drive-emulator.invalid">CNC feed-drive emulator maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
