<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>underact_foxglove</name>
  <version>0.1.0</version>
  <description>foxglove_bridge: the graph's topics, the arm's URDF and its transforms on a Foxglove WebSocket server (foxglove-sdk); the Foxglove layout</description>
  <maintainer email="maintainers@underact.invalid">underact maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>underact_core</exec_depend>
  <exec_depend>underact_bag</exec_depend>
  <exec_depend>underact_description</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>underact_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
