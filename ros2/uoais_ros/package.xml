<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uoais_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 node for UOAIS-Net on the uoais Python package (uoais-rs): /uoais/results, /uoais/vis_img, /get_uoais_results.</description>
  <maintainer email="uoais-rs@example.invalid">uoais-rs developers</maintainer>
  <license>MIT OR Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>message_filters</exec_depend>
  <exec_depend>uoais_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- The `uoais` Python package is installed with pip from this repository (python/). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
