<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>underact_realtime</name>
  <version>0.1.0</version>
  <description>The realtime control process: hardware, both controllers and the supervisor in one loop at the hardware rate</description>
  <maintainer email="maintainers@underact.invalid">underact maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>underact_core</exec_depend>
  <exec_depend>underact_sim</exec_depend>
  <exec_depend>underact_control</exec_depend>
  <exec_depend>underact_board_driver</exec_depend>
  <exec_depend>underact_bag</exec_depend>
  <exec_depend>underact_ros</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
