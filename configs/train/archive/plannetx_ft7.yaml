# PlanNetX fine-tuning, eighth cycle: from the checkpoint shipped 2026-12-15 07:24
# (configs/train/archive/plannetx_ft6.yaml's result) on 500 000 training instances (shards 150-249 added
# by `dataset --train 500000`; the first 300 000 unchanged), 14 epochs (~100 min on 2 cores).
train:
  init_from: plannetx_ros/models/plannetx.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_500k_ft7
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.00008
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 14
  seed: 0
  max_val: 10000
  gamma: 0.98
  threads: 2
  time_budget_s: 6600   # stop by then even if the machine is slow (the best epoch is kept)
