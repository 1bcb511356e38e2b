<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_perception_node</name>
  <version>0.1.0</version>
  <description>Perception node: filters the point cloud, segments the object and estimates the features and hand key points the policy observes.</description>
  <maintainer email="grasp@example.com">Grasp stack team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <!-- sibling packages of this workspace -->
  <exec_depend>grasp_msgs_py</exec_depend>

  <!-- Python libraries with rosdep keys -->
  <exec_depend>python3-numpy</exec_depend>
  <!-- without rosdep keys, from requirements.txt (pip): open3d -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
