<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>underact_core</name>
  <version>0.1.0</version>
  <description>Arm model, partial feedback linearization laws, switching logic and analysis for the underactuated two-link arm (pure Python: no ROS import)</description>
  <maintainer email="maintainers@underact.invalid">underact maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <!-- optional: without it the batch simulator runs its kernel as Python -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-casadi</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-sympy</test_depend>
  <test_depend>python3-mujoco</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
