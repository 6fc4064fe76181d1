# PlanNetX fine-tuning, ninth cycle: from the checkpoint shipped 2026-12-15 (configs/train/archive/plannetx_ft7.yaml's
# result, test trajectory MSE 0.0136) on 850 000 training instances (shards 250-424 added by
# `dataset --train 850000`; the first 500 000 unchanged), 7 epochs (~85 min on 2 cores), with an
# exponential moving average of the weights (half-life ~1400 steps, ~0.4 epoch) used for validation,
# the best checkpoint and the test metrics.
train:
  init_from: plannetx_ros/models/plannetx.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_850k_ft9
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.00006
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 7
  seed: 1
  max_val: 10000
  gamma: 0.98
  threads: 2
  ema: 0.9995
  time_budget_s: 6000   # stop by then even if the machine is slow (the best epoch is kept)
