# The shipped `plannetx` (state-trajectory loss L^x, the paper's PlanNetX with a look-ahead).
#
# Reproduce (from a clean clone, commands from the README; about 1 h on 2 cores):
#   plannetx-ros dataset --out data/paper --train 100000 --val 10000 --test 10000 --shard-size 2000 --seed 0 --overspeed
#   plannetx-ros aggregate --out data/dagger/d0_pol --policy plannetx --checkpoint configs/train/init/plannetx_paper_1450k.pt --n-per-kind 60 --seed 100000 --beta 0 --rng-seed 1
#   plannetx-ros aggregate --out data/dagger/d0_mpc --policy mpc --n-per-kind 40 --seed 200000 --beta 1 --rng-seed 2
#   plannetx-ros aggregate --out data/dagger/val_pol --policy plannetx --checkpoint configs/train/init/plannetx_paper_1450k.pt --n-per-kind 12 --seed 900000 --beta 0 --rng-seed 9
#   plannetx-ros train --config configs/train/plannetx.yaml
#   (then one more DAgger round with the result: configs/train/plannetx.yaml's `rounds` comment below)
#
# Starting point: `configs/train/init/plannetx_paper_1450k.pt`, the model trained on 1.45 M instances
# of the paper's distribution (the fine-tuning chain in configs/train/archive/). It plans the
# paper's distribution well (test trajectory MSE 0.009) but drives far from the MPC in closed loop:
# on the states it visits itself its trajectory MSE is 1.54. This recipe fine-tunes it on sampled
# data plus closed-loop aggregation data (DAgger, `plannetx-ros aggregate`: MPC labels on the states
# the policy and the MPC visit in the synthetic scenario kinds, seeds far from the benchmark's), with
# the a/j box projection on (the jerk and acceleration boxes hold in every plan).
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
  seed: 0
  gamma: 0.98
  threads: 2
  ema: 0.999
  sampling: loss
  sampling_mix: 0.3
