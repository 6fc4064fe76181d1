# PlanNetXEnc, second cycle: from configs/train/archive/plannetx_enc_ft.yaml's result (shipped 2026-12-15
# 09:17), 3 more epochs on the first 300 000 training instances at a smaller peak learning rate.
train:
  init_from: runs/plannetx_enc_from_policy/best.pt
  model: plannetx_enc
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_enc_ft2
  width: 256
  depth: 3
  emb: 32
  heads: 4
  layers: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.00005
  lr_final_factor: 0.02
  batch_size: 256
  epochs: 3
  max_train: 300000
  seed: 2
  max_val: 10000
  gamma: 0.98
  threads: 2
  time_budget_s: 1260
