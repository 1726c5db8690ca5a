<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>underact_experiments</name>
  <version>0.1.0</version>
  <description>Studies of the switched controller: region of attraction, robustness, gains (batch simulator, optionally on a Dask cluster), and the in-process and board studies (switching rules, convergence, outer loops, prototype gains, compact frames, disk full)</description>
  <maintainer email="maintainers@underact.invalid">underact maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>underact_core</exec_depend>
  <exec_depend>underact_ros</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>underact_board_driver</exec_depend>
  <exec_depend>underact_bag</exec_depend>
  <exec_depend>underact_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-dask-distributed</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
