# PlanNetXEnc started from the shipped PlanNetX (2026-12-15 07:24, configs/train/archive/plannetx_ft6.yaml):
# the policy weights copied, the latent columns of its first layer zero (so training starts at
# PlanNetX's plans; see train.init_enc_from_policy), the encoder (the paper's: 3 self-attention
# layers, embedding 32, 4 heads) trained from scratch with it. Same look-ahead as PlanNetX.
train:
  init_from: plannetx_ros/models/plannetx.pt
  model: plannetx_enc
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_enc_from_policy
  width: 256
  depth: 3
  emb: 32
  heads: 4
  layers: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.0001
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 4
  max_train: 300000
  seed: 0
  max_val: 10000
  gamma: 0.98
  threads: 1
  time_budget_s: 5400
