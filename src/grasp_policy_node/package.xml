<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_policy_node</name>
  <version>0.1.0</version>
  <description>Policy node: runs the trained grasp policy (or the scripted baseline) on perception output and commands the hand; includes a disturbance-injection example.</description>
  <maintainer email="grasp@example.com">Grasp stack team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>

  <!-- sibling packages of this workspace -->
  <exec_depend>grasp_msgs_py</exec_depend>
  <exec_depend>grasp_perception_node</exec_depend>

  <!-- Python libraries with rosdep keys -->
  <exec_depend>python3-numpy</exec_depend>
  <!-- without rosdep keys, from requirements.txt (pip): torch, safetensors -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
