# PlanNetX fine-tuning, tenth cycle: from the ninth cycle's best (configs/train/archive/plannetx_ft9.yaml,
# 850 000 instances, weight averaging) on 972 000 training instances (shards 425-485; the first
# 850 000 unchanged; `dataset --splits train --train 972000 --shard-size 2000 --seed 0 --overspeed`
# makes exactly these), epochs and learning rate as below, weight averaging as before.
train:
  init_from: runs/plannetx_850k_ft9/best.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_972k_ft10
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.00004
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 4
  seed: 2
  max_val: 10000
  gamma: 0.98
  threads: 2
  ema: 0.9995
  time_budget_s: 2500   # stop by then even if the machine is slow (the best epoch is kept)
