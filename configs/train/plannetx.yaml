# The shipped `plannetx` (state-trajectory loss L^x, the paper's PlanNetX with a look-ahead), trained
# for closed loop. Whole recipe, from a clean clone (`.venv/bin/plannetx-ros ...`, about 1.5 h on 2 cores):
#
#   # sampled data: the paper's distribution and the widened one (core/sampling.py)
#   dataset --out data/paper --train 100000 --val 10000 --test 10000 --shard-size 2000 --seed 0 --overspeed
#   dataset --out data/wide --train 76000 --val 5000 --test 10000 --shard-size 2000 --seed 1 --overspeed --widened --slack-keep 2.0
#   # round 1: closed-loop aggregation with the paper-distribution model, then fine-tuning
#   aggregate --out data/dagger/d0_pol --policy plannetx --checkpoint configs/train/init/plannetx_paper_1450k.pt --n-per-kind 60 --seed 100000 --beta 0 --rng-seed 1 --workers 2
#   aggregate --out data/dagger/d0_mpc --policy mpc --n-per-kind 40 --seed 200000 --beta 1 --rng-seed 2 --workers 2
#   aggregate --out data/dagger/val_pol --policy plannetx --checkpoint configs/train/init/plannetx_paper_1450k.pt --n-per-kind 12 --seed 900000 --beta 0 --rng-seed 9 --workers 2
#   train --config configs/train/plannetx_round1.yaml
#   # round 2: aggregation with the round-1 model, then fine-tuning
#   aggregate --out data/dagger/d1_pol --policy plannetx --checkpoint runs/plannetx_dagger/best.pt --n-per-kind 60 --seed 300000 --beta 0 --rng-seed 3 --workers 2
#   aggregate --out data/dagger/d1b_mix --policy plannetx --checkpoint runs/plannetx_dagger/best.pt --n-per-kind 60 --seed 400000 --beta 0.3 --rng-seed 4 --workers 2
#   train --config configs/train/plannetx_round2.yaml
#   # round 3: aggregation with the round-2 model, then fine-tuning with the row term of the loss
#   aggregate --out data/dagger/d2_pol --policy plannetx --checkpoint runs/plannetx_dagger2/best.pt --n-per-kind 60 --seed 500000 --beta 0 --rng-seed 5 --workers 2
#   train --config configs/train/plannetx_round3.yaml
#   # round 4: aggregation with the round-3 model, then this file: all data once, a low learning rate
#   aggregate --out data/dagger/d3_pol --policy plannetx --checkpoint runs/plannetx_dagger3/best.pt --n-per-kind 60 --seed 600000 --beta 0 --rng-seed 6 --workers 2
#   train --config configs/train/plannetx.yaml --export plannetx_ros/models/plannetx.pt --overwrite
#
# Why: the starting point `configs/train/init/plannetx_paper_1450k.pt` (trained on 1.45 M instances
# of the paper's distribution, the chain in configs/train/archive/) plans that distribution well
# (test trajectory MSE 0.009) but drives far from the MPC in closed loop: on the states it visits
# itself its trajectory MSE is 1.54. Aggregation (DAgger, `plannetx-ros aggregate`) labels the
# states the policy and the MPC visit in the synthetic scenario kinds (seeds far from the
# benchmark suite's) with the MPC; the widened sampled data covers limits below 10 m/s, standing and
# following leads, cut-outs and small unavoidable violations. The a/j box projection is on, so the
# jerk and acceleration boxes hold in every plan. The last round adds the row term of the loss
# (`w_violation`, train.py `RowPenalty`): an imitation that sits on an active row of the expert (the
# safety distance when following, the limit when cruising) breaks it by its own error half of the
# time; the hinge with a small margin moves it to the feasible side, so its plans pass the check.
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
