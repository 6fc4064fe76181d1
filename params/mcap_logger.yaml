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
    drain_s: 0.2               # s [0, 60], after SIGINT/SIGTERM close once no message came for this long
    drain_max_s: 5.0           # s [0, 600], after SIGINT/SIGTERM close after this at the latest
    max_bag_size: 0            # bytes per MCAP file before a split (0 = no split), like rosbag2
    max_bag_duration_s: 0.0    # s per MCAP file before a split (0 = no split), like rosbag2
    flush_period_s: 1.0        # s [0.01, 3600], hand the open chunk to the OS (what a SIGKILL can lose)
    chunk_size: 262144         # bytes, uncompressed MCAP chunk size
    compression: zstd          # zstd | lz4 | none (per chunk)
