# The stack's one parameter file: grasp_launch (grasp_bringup.launcher) and
# src/grasp_bringup/launch/grasp_stack.launch.py start the three nodes with
#   --ros-args --params-file src/grasp_bringup/config/stack.yaml
# Node defaults (and what each parameter does) are in src/<package>/config/<node>.yaml.
# Overrides: grasp_launch --set sim_node:real_time_factor:=2.0 (or --free-running, --policy ...).

sim_node:
  ros__parameters:
    object: cube
    seed: 0
    # Lockstep on commands: one control period per command answering the latest cloud, exactly
    # the offline environment's step (reproducible, and as fast as the pipeline allows) ...
    lockstep: true
    lockstep_on_command: true
    lockstep_wait_s: 0.1
    # ... capped at 5x real time (0 = uncapped). With lockstep false the simulator runs freely
    # at this factor and the nodes keep up as they can.
    real_time_factor: 5.0
    cloud_rate_hz: 25.0
    joint_state_rate_hz: 100.0
    command_timeout_s: 0.2
    full_frame_clouds: false

perception_node:
  ros__parameters:
    use_sim_time: true
    noise_sigma: 0.0
    noise_seed: 0

policy_node:
  ros__parameters:
    use_sim_time: true
    policy: learned              # grasp_launch --policy auto picks scripted when no model exists
    model_dir: models/ppo_grasp
    fallback_scripted: false
    obs_timeout_s: 0.2
    # The scripted baseline uses BaselineParams' defaults (the baseline_search result);
    # override with scripted_threshold / scripted_torque.
