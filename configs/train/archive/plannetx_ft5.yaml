# PlanNetX fine-tuning, sixth cycle: from the shipped checkpoint (five cosine cycles on the first
# 100 000 training instances) on 200 000 (the first 100 000 are the same instances: shards depend
# only on seed, split and index). More distinct instances against the growing train/test gap.
train:
  init_from: plannetx_ros/models/plannetx.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_200k_ft5
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.0001
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 12
  seed: 0
  max_val: 10000
  gamma: 0.98
  threads: 2
