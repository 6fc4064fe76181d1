# scenario_player node (/plannetx/scenario_player). All parameters are read-only (set at start).
/plannetx/scenario_player:
  ros__parameters:
    scenario: braking          # braking | speed_limit_down | speed_limit_up | cut_in, or <kind>_<seed>
    seed: 0                    # [0, 2^31-1]
    mode: lockstep             # lockstep (wait for the matching plan) | realtime (wall-clock ticks)
    rate_hz: 0.0               # Hz [0, 1000], realtime tick rate; 0 = 1/t_d
    plan_timeout_s: 1.0        # s [0.001, 3600], lockstep wait per try (wall time)
    plan_retries: 2            # [0, 1000], re-publications before the braking control is applied
    min_step_period_s: 0.0     # s [0, 10], lockstep pacing (0 = as fast as plans come)
    wait_for_subscribers: 1    # [0, 100], start once this many subscribers see scenario/ego_state
    wait_for_logger: false     # also wait until mcap_logger/status reports every recorded topic connected
    wait_for_planner_s: 30.0   # s [0, 3600], start anyway after this
    start_time_s: 0.0          # s [0, 1e9], simulated time (stamps, /clock) of step 0
    exit_on_done: false        # exit the process when the scenario ends
    frame_id: road
    qos_depth: 10              # [1, 10000]
