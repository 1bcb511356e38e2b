# Defaults of policy_node (grasp_policy_node.policy_node).
policy_node:
  ros__parameters:
    use_sim_time: true           # obs_timeout_s and the hold timer run on the simulator's /clock
    policy: learned              # learned (model_dir) | scripted (the baseline)
    model_dir: models/ppo_grasp  # relative to the working directory
    fallback_scripted: false     # a missing/broken model is fatal (exit 1) unless this is true
    obs_timeout_s: 0.2           # no observation for this long (sim s) -> hold still
    stamp_tolerance_s: 0.2       # time rule: stamps further ahead of/behind /clock are dropped
    hold_rate_hz: 25.0
    action_cutoff_hz: 0.0        # 0: the model card's (the filter the policy was trained with)
    action_rate_hz: 25.0
    stats_period_s: 2.0
    log_throttle_s: 2.0
    trace_dir: ""                # per-frame event trace, <dir>/<node>-<pid>.csv; empty: off
