# PlanNetX fine-tuning, eleventh cycle: from the tenth cycle's best (configs/train/archive/plannetx_ft10.yaml,
# the plannetx shipped on 2026-12-15 at 13:35) on 1 450 000 training instances (shards 0-724; the
# first 972 000 unchanged; `dataset --splits train --train 1450000 --shard-size 2000 --seed 0
# --overspeed` makes exactly these), with loss-proportional importance sampling of the training
# instances (`sampling: loss`, uniform share 0.2; A/B in BENCHMARKS.md, 2026-12-15 fourth session).
train:
  init_from: runs/plannetx_972k_ft10/best.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_1450k_ft11
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.00004
  lr_final_factor: 0.01
  batch_size: 256
  epochs: 7
  seed: 3
  max_val: 10000
  gamma: 0.98
  threads: 2
  ema: 0.9995
  sampling: loss
  sampling_mix: 0.2
  time_budget_s: 6000   # stop by then even if the machine is slow (the best epoch is kept)
