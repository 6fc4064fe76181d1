# OCP constants of the longitudinal MPC (SI units). Equal to OcpConfig() defaults (a test checks).
# N = 30 stages of t_d = 0.2 s: a 6 s look-ahead, about the paper's average scenario length.
/**:
  ros__parameters:
    ocp:
      horizon: 30            # N, stages
      t_d: 0.2               # s, discretisation step
      gamma: 0.98            # stage-cost discount (paper)
      w_a: 1.0               # weight on a^2 (comfort)
      w_j: 0.5               # weight on j^2 (comfort)
      w_u: 0.05              # weight on snap^2
      w_s: 0.3               # linear progress reward on s
      w_slack_dist: 10000.0  # quadratic slack weight of the safety-distance constraint
      w_slack_a_terminal: 100.0  # quadratic slack weight of a_N = 0
      v_min: 0.0             # m/s, no reversing
      v_max: 36.0            # m/s, 130 km/h
      a_min: -5.0            # m/s^2, firm braking
      a_max: 3.0             # m/s^2
      j_min: -4.0            # m/s^3
      j_max: 4.0             # m/s^3
      d_min: 2.5             # m, standstill gap
      t_brake: 1.0           # s, reaction time (1 s time gap at equal speed)
      a_brake: 5.0           # m/s^2, braking magnitude in the safety distance (= |a_min|)
      t_acc: 1.0             # s, lead keeps its acceleration this long in the prediction
