"""ros2 launch grasp_bringup grasp_stack.launch.py [params_file:=...] [policy:=scripted]

For full ROS 2 installs (launch_ros): the same three executables with the same parameter file
as grasp_launch (grasp_bringup.launcher), which is what to use with the pip-installed wheels.
Only the nodes are started; the scenarios (demo) are grasp_launch's. Keep NODES and the
parameter file in step with the launcher.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = (  # (package, executable = node name): as grasp_bringup.processes.NODES
    ("grasp_sim_node", "sim_node"),
    ("grasp_perception_node", "perception_node"),
    ("grasp_policy_node", "policy_node"),
)


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory("grasp_bringup"), "config", "stack.yaml"
    )  # installed from src/grasp_bringup/config/stack.yaml
    params = LaunchConfiguration("params_file")
    policy = LaunchConfiguration("policy")
    nodes = []
    for package, executable in NODES:
        overrides = [params]
        if executable == "policy_node":
            overrides.append({"policy": policy})
        nodes.append(
            Node(
                package=package,
                executable=executable,
                name=executable,
                parameters=overrides,
                output="screen",
                emulate_tty=True,
            )
        )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file",
                default_value=default_params,
                description="the stack's parameter file",
            ),
            DeclareLaunchArgument(
                "policy", default_value="learned", description="learned | scripted"
            ),
            *nodes,
        ]
    )
