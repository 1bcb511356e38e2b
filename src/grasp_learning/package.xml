<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_learning</name>
  <version>0.1.0</version>
  <description>Offline training, evaluation and plotting of grasp policies on the simulator.</description>
  <maintainer email="grasp@example.com">Grasp stack team</maintainer>
  <license>Apache-2.0</license>

  <!-- sibling packages of this workspace -->
  <exec_depend>grasp_msgs_py</exec_depend>
  <exec_depend>grasp_sim_node</exec_depend>
  <exec_depend>grasp_perception_node</exec_depend>
  <exec_depend>grasp_policy_node</exec_depend>
  <!-- grasp_table's stack rows: the three nodes started and driven as grasp_launch does -->
  <exec_depend>grasp_bringup</exec_depend>

  <!-- Python libraries with rosdep keys -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- without rosdep keys, from requirements.txt (pip): torch, stable-baselines3, gymnasium, tensorboard, safetensors,
       ray (grasp_study) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
