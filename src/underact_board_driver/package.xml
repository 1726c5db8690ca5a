<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>underact_board_driver</name>
  <version>0.1.0</version>
  <description>Serial driver and board emulator for the underactuated arm prototype: framed binary protocol to the dsPIC board, joint states from encoder counts, torque commands to PWM duty</description>
  <maintainer email="maintainers@underact.invalid">underact maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>underact_core</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>underact_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-numpy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
