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
#   # round 2: aggregation with the round-1 model, then this file
#   aggregate --out data/dagger/d1_pol --policy plannetx --checkpoint runs/plannetx_dagger/best.pt --n-per-kind 60 --seed 300000 --beta 0 --rng-seed 3 --workers 2
#   train --config configs/train/plannetx.yaml --export plannetx_ros/models/plannetx.pt --overwrite
#
# Why: the starting point `configs/train/init/plannetx_paper_1450k.pt` (trained on 1.45 M instances
# of the paper's distribution, the chain in configs/train/archive/) plans that distribution well
# (test trajectory MSE 0.009) but drives far from the MPC in closed loop: on the states it visits
# itself its trajectory MSE is 1.54. Aggregation (DAgger, `plannetx-ros aggregate`) labels the
# states the policy and the MPC visit in the synthetic scenario kinds (seeds far from the
# benchmark suite's) with the MPC; the widened sampled data covers limits below 10 m/s, standing and
# following leads, cut-outs and small unavoidable violations. The a/j box projection is on, so the
# jerk and acceleration boxes hold in every plan.
train:
  init_from: runs/plannetx_dagger/best.pt
  model: plannetx
  train_data: data/dagger/d1_pol,data/dagger/d1_pol,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train
  max_train: 230000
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
  epochs: 4
  seed: 1
  gamma: 0.98
  threads: 2
  ema: 0.999
  sampling: loss
  sampling_mix: 0.3
