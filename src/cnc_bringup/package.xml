<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cnc_bringup</name>
  <version>0.1.0</version>
  <description>Configuration, launch files, graph runner and the cnc command line of the CNC feed-drive emulator.</description>
  <maintainer email="maintainers@cnc-feed-drive-emulator.invalid">CNC feed-drive emulator maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>cnc_core</exec_depend>
  <exec_depend>cnc_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>axis_servo</exec_depend>
  <exec_depend>cnc_interpolator</exec_depend>
  <exec_depend>drive_plant_sim</exec_depend>
  <exec_depend>contour_monitor</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
