# Defaults of perception_node (grasp_perception_node.perception_node).
perception_node:
  ros__parameters:
    use_sim_time: true           # stamps come from the simulator's /clock
    noise_sigma: 0.0             # Eq. 7 noise on the raw merged cloud (m); 0 = off
    noise_seed: 0
    filter_rate_hz: 25.0         # the q / tau low-pass filters' rate (= the cloud rate)
    q_cutoff_hz: 10.0
    tau_cutoff_hz: 10.0
    color_tol: 8                 # segmentation: max per-channel difference to the object colour
    publish_debug: true          # 32-point cloud + key-point markers (only while subscribed)
    stamp_tolerance_s: 0.2       # time rule: stamps further ahead of/behind /clock are dropped
    stats_period_s: 2.0
    log_throttle_s: 2.0
    trace_dir: ""                # per-frame event trace, <dir>/<node>-<pid>.csv; empty: off
