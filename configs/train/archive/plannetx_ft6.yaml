# PlanNetX fine-tuning, seventh cycle: from configs/train/archive/plannetx_ft5.yaml's result (the shipped
# checkpoint of 2026-12-15 06:38) on 300 000 training instances (shards 100-149 added; the first
# 200 000 unchanged), a smaller peak learning rate, 9 epochs.
train:
  init_from: runs/plannetx_200k_ft5/best.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_300k_ft6
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.00005
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 9
  seed: 0
  max_val: 10000
  gamma: 0.98
  threads: 2
  time_budget_s: 2400   # stop by then even if the machine is slow (the best epoch is kept)
