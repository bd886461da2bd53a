<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cnc_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 plumbing of the CNC feed-drive emulator: the topic and QoS contract, the CDR wire codec, the lockstep wait set, polled spin, parameter descriptors from the schema, the node process harness.</description>
  <maintainer email="maintainers@cnc-feed-drive-emulator.invalid">CNC feed-drive emulator maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>cnc_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosidl_parser</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosbags</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>std_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
