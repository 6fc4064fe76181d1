# planner node (/plannetx/planner). Pass with params/ocp.yaml (the OCP constants, ocp.* parameters).
/plannetx/planner:
  ros__parameters:
    planner: mpc               # active backend, switchable at runtime (`plannetx-ros swap NAME`); one of `plannetx-ros planners`
    # preload_planners: [mpc, brake]   # read-only; backends built at start-up in the background (unset/empty = all registered)
    max_input_age_s: 0.5       # s [0, 3600]; lead prediction older than this (ego stamp - lead stamp) is stale
    stale_lead_policy: brake   # brake | drop | use: what a stale lead prediction does
    missing_lead_policy: free_road  # free_road | brake: before any lead prediction arrived
    sync_window_s: 0.05        # s [0, 10], wall time an ego state waits for its lead prediction (0 = never)
    prepare_planner: ""        # probe: set to a backend name to build it ahead of a switch; succeeds once built
    frame_id: road             # read-only; header.frame_id of plan/controls
    qos_depth: 10              # read-only [1, 10000]
    executor: direct           # read-only; direct | single | multi (the executor that spins the node)
    executor_threads: 2        # read-only [2, 64]; threads of the multi executor
