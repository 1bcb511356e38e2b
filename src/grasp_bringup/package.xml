<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the grasp stack: the stack's parameter file (config/stack.yaml), the launch file, grasp_launch (start the three nodes, run the demo scenario, stop them) and StackClient (drive a running stack through its services).</description>
  <maintainer email="grasp@example.com">Grasp stack team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <!-- launch/grasp_stack.launch.py (ros2 launch) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- sibling packages of this workspace: the contract, and the three nodes it starts -->
  <exec_depend>grasp_msgs_py</exec_depend>
  <exec_depend>grasp_sim_node</exec_depend>
  <exec_depend>grasp_perception_node</exec_depend>
  <exec_depend>grasp_policy_node</exec_depend>

  <!-- Python libraries with rosdep keys -->
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
