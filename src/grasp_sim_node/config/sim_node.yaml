# Defaults of sim_node (grasp_sim_node.sim_node): the values it declares, with what they do.
# Use:  sim_node --ros-args --params-file <this file>   (descriptions: the node's ParameterDescriptors)
sim_node:
  ros__parameters:
    object: cube                 # first episode's object: a known name or a mesh (.stl/.obj) path
    seed: 0                      # episode k without its own seed samples from default_rng([seed, k])
    real_time_factor: 1.0        # sim s per wall s; 0 = as fast as possible (a cap in lockstep)
    lockstep: false              # true: one control period per /grasp/step call ...
    lockstep_on_command: false   # ... or per command answering the latest cloud
    lockstep_wait_s: 0.1         # lockstep: re-publish the latest frame after this long unanswered
    cloud_rate_hz: 25.0          # camera clouds (at control-period ends, so at most 25 Hz)
    joint_state_rate_hz: 100.0   # /joint_states, poses, /clock
    command_timeout_s: 0.2       # watchdog (sim s, 5 control periods): no fresh command -> wrist stops, fingers hold
    sim_cache_size: 4            # simulators (one per object) kept; least recently used freed
    full_frame_clouds: false     # false: only the object (and the hand hiding it); same object points
    stats_period_s: 2.0          # ~/stats period (wall s)
    log_throttle_s: 2.0          # one log line per kind of bad input per this long
    trace_dir: ""                # per-frame event trace, <dir>/<node>-<pid>.csv; empty: off
