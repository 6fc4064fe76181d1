# Recipe of the shipped `plannetx` (PlanNetX, state-trajectory loss L^x, look-ahead), trained for
# closed loop by DAgger. The file is the whole recipe; from a clean clone:
#
#   .venv/bin/plannetx-ros recipe configs/train/plannetx.yaml --dry-run     # the steps and their state
#   .venv/bin/plannetx-ros recipe configs/train/plannetx.yaml --overwrite   # run them (--overwrite: the export
#                                                                            # replaces the checkpoint in git)
#
# Starting point: `configs/train/init/plannetx_paper_1450k.pt` (+ .json), the paper-distribution model.
# It is NOT made by this recipe: it came from the fine-tuning chain in `configs/train/archive/`
# (plannetx_ft.yaml ... plannetx_ft11.yaml, each `init_from` the previous cycle's best, on a
# `data/expert` folder of up to 1.45 M paper-distribution instances that is no longer kept); its JSON
# records the last cycle's train_config and dataset identity. The recipe starts from the file.
#
# Why the rounds: the starting point plans the paper's distribution well (test trajectory MSE 0.009)
# but drives far from the MPC in closed loop (trajectory MSE 1.54 on the states it visits itself).
# Each round drives the synthetic scenario kinds (seeds far from the benchmark suite's, perturbed
# starts) with the previous round's model, labels every visited problem with the MPC
# (`plannetx-ros aggregate`) and fine-tunes on all data so far; the widened sampled data cover limits
# below 10 m/s, standing and followed leads, cut-outs and small unavoidable violations. The a/j box
# projection is on (the jerk and acceleration boxes hold in every plan); from round 3 the row term of
# the loss (`w_violation`, train.py `RowPenalty`) moves imitations that sit on an active row of the
# expert (the safety distance when following, the limit when cruising) to its feasible side.
#
# The aggregation folders d0_pol and d4_pol on the training machine record their checkpoint as
# `shipped` (they were collected with the then-shipped model: the paper-distribution one, and
# round 4's); the recipe names those files explicitly.
datasets:
  # the paper's distribution (core/sampling.py) and the widened one
  - {out: data/paper, train: 100000, val: 10000, test: 10000, shard_size: 2000, seed: 0, overspeed: true, workers: 2}
  - {out: data/wide, train: 76000, val: 5000, test: 10000, shard_size: 2000, seed: 1, overspeed: true,
     widened: true, slack_keep: 2.0, workers: 2}
  # more of the paper's distribution, new draws (seed 2), for the rounds from 18 on
  - {out: data/paper2, train: 200000, splits: train, shard_size: 2000, seed: 2, overspeed: true, workers: 2}
rounds:
  - name: round1      # the paper-distribution model on the first closed-loop data, 3 epochs of a 6-epoch schedule
    aggregate:
      - {out: data/dagger/d0_pol, policy: plannetx, checkpoint: configs/train/init/plannetx_paper_1450k.pt,
         n_per_kind: 60, seed: 100000, beta: 0, rng_seed: 1, workers: 2}
      - {out: data/dagger/d0_mpc, policy: mpc, n_per_kind: 40, seed: 200000, beta: 1, rng_seed: 2, workers: 2}
      - {out: data/dagger/val_pol, policy: plannetx, checkpoint: configs/train/init/plannetx_paper_1450k.pt,
         n_per_kind: 12, seed: 900000, beta: 0, rng_seed: 9, workers: 2}
    train:
      init_from: configs/train/init/plannetx_paper_1450k.pt
      model: plannetx
      train_data: data/paper/train,data/dagger/d0_pol,data/dagger/d0_pol,data/dagger/d0_mpc
      val_data: data/paper/val,data/dagger/val_pol
      test_data: data/paper/test
      out: runs/plannetx_dagger
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0002
      lr_final_factor: 0.02
      batch_size: 256
      epochs: 6
      stop_after: 3
      seed: 0
      gamma: 0.98
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
  - name: round2      # round 1's model on its own states (pure and mixed with the MPC), the widened data
    aggregate:
      - {out: data/dagger/d1_pol, policy: plannetx, checkpoint: runs/plannetx_dagger/best.pt,
         n_per_kind: 60, seed: 300000, beta: 0, rng_seed: 3, workers: 2}
      - {out: data/dagger/d1b_mix, policy: plannetx, checkpoint: runs/plannetx_dagger/best.pt,
         n_per_kind: 60, seed: 400000, beta: 0.3, rng_seed: 4, workers: 2}
    train:
      init_from: runs/plannetx_dagger/best.pt
      model: plannetx
      train_data: data/dagger/d1_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train
      max_train: 200000
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger2
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.02
      batch_size: 256
      epochs: 3
      seed: 1
      gamma: 0.98
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
  - name: round3      # round 2's model on its own states, with the row term of the loss
    aggregate:
      - {out: data/dagger/d2_pol, policy: plannetx, checkpoint: runs/plannetx_dagger2/best.pt,
         n_per_kind: 60, seed: 500000, beta: 0, rng_seed: 5, workers: 2}
    train:
      init_from: runs/plannetx_dagger2/best.pt
      model: plannetx
      train_data: data/dagger/d2_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train
      max_train: 200000
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger3
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.00005
      lr_final_factor: 0.02
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 2
      gamma: 0.98
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
  - name: round4      # round 3's model on its own states; all data once, a low learning rate
    aggregate:
      - {out: data/dagger/d3_pol, policy: plannetx, checkpoint: runs/plannetx_dagger3/best.pt,
         n_per_kind: 60, seed: 600000, beta: 0, rng_seed: 6, workers: 2}
    train:
      init_from: runs/plannetx_dagger3/best.pt
      model: plannetx
      train_data: data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger4
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.00003
      lr_final_factor: 0.03
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 3
      gamma: 0.98
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
  - name: round5      # round 4's model on 100 scenarios per kind of its own states; the paper data twice
    aggregate:
      - {out: data/dagger/d4_pol, policy: plannetx, checkpoint: runs/plannetx_dagger4/best.pt,
         n_per_kind: 100, seed: 700000, beta: 0, rng_seed: 7, workers: 2}
    train:
      init_from: runs/plannetx_dagger4/best.pt
      model: plannetx
      train_data: data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger5
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.03
      batch_size: 256
      epochs: 4
      w_violation: 1.0
      seed: 5
      gamma: 0.98
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true   # expert plans that break a box: irreducible for the projected network
  - name: round6      # round 5's model on its own states, 150 more scenarios of each of the seven kinds farthest
                      # from the MPC; gamma 0.8 (the discount of L^x, W = I): more weight on the early stages,
                      # which decide the applied control (BENCHMARKS.md, "Training rounds")
    aggregate:
      - {out: data/dagger/d5_pol, policy: plannetx, checkpoint: runs/plannetx_dagger5/best.pt,
         n_per_kind: 100, seed: 1000000, beta: 0, rng_seed: 10, workers: 2}
      - {out: data/dagger/d5_hard, policy: plannetx, checkpoint: runs/plannetx_dagger5/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low",
         n_per_kind: 150, seed: 1100000, beta: 0, rng_seed: 11, workers: 2}
    train:
      init_from: runs/plannetx_dagger5/best.pt
      model: plannetx
      train_data: data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger6_g80
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.00005
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 6
      gamma: 0.8
      threads: 1
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round7      # round 6's model on its own states, the same kinds and counts
    aggregate:
      - {out: data/dagger/d6_pol, policy: plannetx, checkpoint: runs/plannetx_dagger6_g80/best.pt,
         n_per_kind: 100, seed: 1200000, beta: 0, rng_seed: 12, workers: 2}
      - {out: data/dagger/d6_hard, policy: plannetx, checkpoint: runs/plannetx_dagger6_g80/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low",
         n_per_kind: 150, seed: 1300000, beta: 0, rng_seed: 13, workers: 2}
    train:
      init_from: runs/plannetx_dagger6_g80/best.pt
      model: plannetx
      train_data: data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger7_g80
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.00005
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 7
      gamma: 0.8
      threads: 1
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round8      # round 7's model on its own states, the same kinds and counts
    aggregate:
      - {out: data/dagger/d7_pol, policy: plannetx, checkpoint: runs/plannetx_dagger7_g80/best.pt,
         n_per_kind: 100, seed: 1400000, beta: 0, rng_seed: 14, workers: 2}
      - {out: data/dagger/d7_hard, policy: plannetx, checkpoint: runs/plannetx_dagger7_g80/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low",
         n_per_kind: 150, seed: 1500000, beta: 0, rng_seed: 15, workers: 2}
    train:
      init_from: runs/plannetx_dagger7_g80/best.pt
      model: plannetx
      train_data: data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger8
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.00005
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 8
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round9      # round 8's model, one more epoch on the same data at twice the learning rate (no new data):
                      # the held-out check went from 0.405 to 0.379 m (BENCHMARKS.md, "Training rounds")
    train:
      init_from: runs/plannetx_dagger8/best.pt
      model: plannetx
      train_data: data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger9
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 1
      w_violation: 1.0
      seed: 9
      gamma: 0.8
      threads: 1
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round10     # round 9's model on its own states; speed_limit_down joins the kinds farthest from the MPC
    aggregate:
      - {out: data/dagger/d9_pol, policy: plannetx, checkpoint: runs/plannetx_dagger9/best.pt,
         n_per_kind: 100, seed: 1600000, beta: 0, rng_seed: 16, workers: 2}
      - {out: data/dagger/d9_hard, policy: plannetx, checkpoint: runs/plannetx_dagger9/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 1700000, beta: 0, rng_seed: 17, workers: 2}
    train:
      init_from: runs/plannetx_dagger9/best.pt
      model: plannetx
      train_data: data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger10
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 10
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round11     # round 10's model on its own states, the same kinds and counts
    aggregate:
      - {out: data/dagger/d10_pol, policy: plannetx, checkpoint: runs/plannetx_dagger10/best.pt,
         n_per_kind: 100, seed: 1800000, beta: 0, rng_seed: 18, workers: 2}
      - {out: data/dagger/d10_hard, policy: plannetx, checkpoint: runs/plannetx_dagger10/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 1900000, beta: 0, rng_seed: 19, workers: 2}
    train:
      init_from: runs/plannetx_dagger10/best.pt
      model: plannetx
      train_data: data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger11
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 11
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round12     # round 11's model on its own states, the same kinds and counts
    aggregate:
      - {out: data/dagger/d11_pol, policy: plannetx, checkpoint: runs/plannetx_dagger11/best.pt,
         n_per_kind: 100, seed: 2200000, beta: 0, rng_seed: 22, workers: 2}
      - {out: data/dagger/d11_hard, policy: plannetx, checkpoint: runs/plannetx_dagger11/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 2300000, beta: 0, rng_seed: 23, workers: 2}
    train:
      init_from: runs/plannetx_dagger11/best.pt
      model: plannetx
      train_data: data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger12
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 12
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round13     # round 12's model on its own states, the same kinds and counts
    aggregate:
      - {out: data/dagger/d12_pol, policy: plannetx, checkpoint: runs/plannetx_dagger12/best.pt,
         n_per_kind: 100, seed: 2400000, beta: 0, rng_seed: 24, workers: 2}
      - {out: data/dagger/d12_hard, policy: plannetx, checkpoint: runs/plannetx_dagger12/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 2500000, beta: 0, rng_seed: 25, workers: 2}
    train:
      init_from: runs/plannetx_dagger12/best.pt
      model: plannetx
      train_data: data/dagger/d12_hard,data/dagger/d12_pol,data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger13
      width: 256
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 13
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round14     # round 13's model on its own states, the same kinds and counts; the policy widened
    # from 256 to 384 units per layer (function-preserving: TrainConfig.init_from of a narrower PlanNetX,
    # train.init_wider_from_policy), the rest as round 13. The run folder keeps the name it was made under.
    aggregate:
      - {out: data/dagger/d13_pol, policy: plannetx, checkpoint: runs/plannetx_dagger13/best.pt,
         n_per_kind: 100, seed: 2600000, beta: 0, rng_seed: 26, workers: 2}
      - {out: data/dagger/d13_hard, policy: plannetx, checkpoint: runs/plannetx_dagger13/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 2700000, beta: 0, rng_seed: 27, workers: 2}
    train:
      init_from: runs/plannetx_dagger13/best.pt
      model: plannetx
      train_data: data/dagger/d13_hard,data/dagger/d13_pol,data/dagger/d12_hard,data/dagger/d12_pol,data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/exp_w384
      width: 384
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 14
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round15     # round 14's model on its own states, the same kinds and counts, plus the training kinds
    # close_follow (with rounds 13 and 14: the ego starts inside the safety distance behind a braking lead)
    # and noisy_follow (with round 14: a recorded lead with NGSIM-like measured acceleration), noisy_follow
    # counted twice; 2 epochs from round 14 at width 384. The aggregation d14_nf records its checkpoint as
    # `shipped` (round 14 was the shipped model, the same file as runs/exp_w384/best.pt).
    aggregate:
      - {out: data/dagger/d14_pol, policy: plannetx, checkpoint: runs/exp_w384/best.pt,
         n_per_kind: 100, seed: 4100000, beta: 0, rng_seed: 41, workers: 2}
      - {out: data/dagger/d14_hard, policy: plannetx, checkpoint: runs/exp_w384/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 4200000, beta: 0, rng_seed: 42, workers: 2}
      - {out: data/dagger/d13_cf, policy: plannetx, checkpoint: runs/plannetx_dagger13/best.pt,
         kinds: close_follow, n_per_kind: 300, seed: 4000000, beta: 0, rng_seed: 40, workers: 2}
      - {out: data/dagger/d14_cf, policy: plannetx, checkpoint: runs/exp_w384/best.pt,
         kinds: close_follow, n_per_kind: 300, seed: 4300000, beta: 0, rng_seed: 43, workers: 2}
      - {out: data/dagger/d14_nf, policy: plannetx, checkpoint: runs/exp_w384/best.pt,
         kinds: noisy_follow, n_per_kind: 800, seed: 4400000, beta: 0, rng_seed: 44, workers: 2}
    train:
      init_from: runs/exp_w384/best.pt
      model: plannetx
      train_data: data/dagger/d14_nf,data/dagger/d14_nf,data/dagger/d14_cf,data/dagger/d14_hard,data/dagger/d14_pol,data/dagger/d13_cf,data/dagger/d13_hard,data/dagger/d13_pol,data/dagger/d12_hard,data/dagger/d12_pol,data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_dagger15n
      width: 384
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 16
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: round16     # round 15's model on its own states only, in larger numbers: every kind (750 per kind),
    # the hard kinds (800 more), close_follow (900), noisy_follow (2400), a policy/MPC mixture (beta 0.3)
    # and the MPC's own states, with the sampled data; 2 epochs from round 15 at width 384. The earlier
    # rounds' aggregations are left out: they hold the states of earlier, worse policies, and DAgger
    # labels the states the current policy visits. Validation on round 15's own states (val_pol15).
    aggregate:
      - {out: data/dagger/d15_pol, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         n_per_kind: 150, seed: 4800000, beta: 0, rng_seed: 48, workers: 2}
      - {out: data/dagger/d15_hard, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 200, seed: 4900000, beta: 0, rng_seed: 49, workers: 2}
      - {out: data/dagger/d15_nf, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         kinds: noisy_follow, n_per_kind: 800, seed: 5300000, beta: 0, rng_seed: 53, workers: 2}
      - {out: data/dagger/d15_cf, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         kinds: close_follow, n_per_kind: 300, seed: 5200000, beta: 0, rng_seed: 52, workers: 2}
      - {out: data/dagger/d15_mix, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         n_per_kind: 100, seed: 5400000, beta: 0.3, rng_seed: 54, workers: 2}
      - {out: data/dagger/d15_mpc, policy: mpc, n_per_kind: 60, seed: 5500000, beta: 1, rng_seed: 55, workers: 2}
      - {out: data/dagger/val_pol15, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         n_per_kind: 12, seed: 5600000, beta: 0, rng_seed: 56, workers: 2}
      - {out: data/dagger/d15_polb, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         n_per_kind: 600, seed: 6000000, beta: 0, rng_seed: 60, workers: 2}
      - {out: data/dagger/d15_hardb, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 600, seed: 6100000, beta: 0, rng_seed: 61, workers: 2}
      - {out: data/dagger/d15_nfb, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         kinds: noisy_follow, n_per_kind: 1600, seed: 6200000, beta: 0, rng_seed: 62, workers: 2}
      - {out: data/dagger/d15_cfb, policy: plannetx, checkpoint: runs/plannetx_dagger15n/best.pt,
         kinds: close_follow, n_per_kind: 600, seed: 6300000, beta: 0, rng_seed: 63, workers: 2}
    train:
      init_from: runs/plannetx_dagger15n/best.pt
      model: plannetx
      train_data: data/dagger/d15_nfb,data/dagger/d15_nf,data/dagger/d15_cfb,data/dagger/d15_cf,data/dagger/d15_hardb,data/dagger/d15_hard,data/dagger/d15_polb,data/dagger/d15_pol,data/dagger/d15_mix,data/dagger/d15_mpc,data/wide/train,data/paper/train,data/paper/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol15
      test_data: data/wide/test
      out: runs/r16a
      width: 384
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 17
      gamma: 0.8
      threads: 1
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: average16   # the weights of round 15 and round 16 averaged, half each (core/learning/average.py):
    # round 16 alone is closer to the MPC in real traffic but farther on `stop_and_go`; the average keeps
    # both gains (BENCHMARKS.md, "Training rounds"; weights 0.35 and 0.65 measured alike)
    average:
      checkpoints: [runs/plannetx_dagger15n/best.pt, runs/r16a/best.pt]
      weights: [0.5, 0.5]
      out: runs/plannetx_avg16.pt
      test_data: data/wide/test
  - name: round18     # average16's model on its own states (every kind 300, the hard kinds 300 more, noisy_follow
    # 1200, counted twice, close_follow 450), with round 16's own states (d16_*: aggregations of a round 17
    # that is not shipped), round 15's larger aggregations, the MPC's own states, the widened data and 300 000
    # instances of the paper's distribution (data/paper2 is new draws, not a second copy of data/paper);
    # 2 epochs from average16 at width 384.
    aggregate:
      - {out: data/dagger/da16_pol, policy: plannetx, checkpoint: runs/plannetx_avg16.pt,
         n_per_kind: 300, seed: 7000000, beta: 0, rng_seed: 70, workers: 2}
      - {out: data/dagger/val_pola16, policy: plannetx, checkpoint: runs/plannetx_avg16.pt,
         n_per_kind: 12, seed: 7400000, beta: 0, rng_seed: 74, workers: 2}
      - {out: data/dagger/da16_hard, policy: plannetx, checkpoint: runs/plannetx_avg16.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 300, seed: 7100000, beta: 0, rng_seed: 71, workers: 2}
      - {out: data/dagger/da16_nf, policy: plannetx, checkpoint: runs/plannetx_avg16.pt,
         kinds: noisy_follow, n_per_kind: 1200, seed: 7200000, beta: 0, rng_seed: 72, workers: 2}
      - {out: data/dagger/da16_cf, policy: plannetx, checkpoint: runs/plannetx_avg16.pt,
         kinds: close_follow, n_per_kind: 450, seed: 7300000, beta: 0, rng_seed: 73, workers: 2}
      - {out: data/dagger/d16_pol, policy: plannetx, checkpoint: runs/r16a/best.pt,
         n_per_kind: 300, seed: 6500000, beta: 0, rng_seed: 65, workers: 2}
      - {out: data/dagger/d16_sg, policy: plannetx, checkpoint: runs/r16a/best.pt,
         kinds: stop_and_go, n_per_kind: 800, seed: 6600000, beta: 0, rng_seed: 66, workers: 2}
      - {out: data/dagger/d16_nf, policy: plannetx, checkpoint: runs/r16a/best.pt,
         kinds: noisy_follow, n_per_kind: 600, seed: 6700000, beta: 0, rng_seed: 67, workers: 2}
    train:
      init_from: runs/plannetx_avg16.pt
      model: plannetx
      train_data: data/dagger/da16_nf,data/dagger/da16_nf,data/dagger/da16_cf,data/dagger/da16_hard,data/dagger/da16_pol,data/dagger/d16_pol,data/dagger/d16_nf,data/dagger/d16_sg,data/dagger/d15_nfb,data/dagger/d15_cfb,data/dagger/d15_hardb,data/dagger/d15_mpc,data/wide/train,data/paper/train,data/paper2/train
      val_data: data/paper/val,data/wide/val,data/dagger/val_pola16
      test_data: data/wide/test
      out: runs/r18
      width: 384
      depth: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      project: true
      lr: 0.0001
      lr_final_factor: 0.06
      batch_size: 256
      epochs: 2
      w_violation: 1.0
      seed: 19
      gamma: 0.8
      threads: 2
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
      drop_box_breaking: true
  - name: average18   # average16 and round 18 averaged, 0.3 / 0.7 (core/learning/average.py): round 18 alone is
    # closer to the MPC in real traffic and open loop and farther on `speed_limit_up` and `multi_cut_in`; the
    # average keeps most of the real-traffic gain and half of the synthetic loss (BENCHMARKS.md, "Training rounds")
    average:
      checkpoints: [runs/plannetx_avg16.pt, runs/r18/best.pt]
      weights: [0.3, 0.7]
      out: runs/plannetx_avg18.pt
      test_data: data/wide/test
export: plannetx_ros/models/plannetx.pt
