# mcap_logger node (/plannetx/mcap_logger). All parameters are read-only (set at start).
/plannetx/mcap_logger:
  ros__parameters:
    output: ""                 # bag folder to create (must not exist); "" = bags/plannetx_<UTC time>
    topics:                    # relative names are in /plannetx; types of unknown topics are discovered
      - scenario/ego_state
      - scenario/lead_prediction
      - scenario/speed_limit
      - scenario/status
      - planner/plan
      - planner/controls
      - planner/status
      - /clock
    qos_depth: 1000            # [1, 100000] subscription queue
    reliability: reliable      # reliable | best_effort
    status_period_s: 1.0       # s [0, 3600], period of mcap_logger/status (0 = off)
    drain_s: 0.2               # s [0, 60], keep taking queued messages after SIGINT/SIGTERM
