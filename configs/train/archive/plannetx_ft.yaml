# PlanNetX fine-tuning: a second, shorter cosine cycle from the best 26-epoch checkpoint. Width 256 instead of the paper's 512: ~4x cheaper per
# step, which is what the 0.5 ms planning-time target and the 2-core CPU training budget need.
train:
  init_from: runs/plannetx_100k/best.pt   # second cosine cycle (warm restart) from the 26-epoch run
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_100k_ft
  width: 256
  depth: 3
  # Look-ahead: lead [gap, v] at these later stages are added to the stage input (the paper's
  # PlanNetX sees only p_k and cannot anticipate a cut-in). Free at inference (parameter-only).
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  lr: 0.0003
  lr_final_factor: 0.01
  batch_size: 128
  epochs: 8
  seed: 0
  max_val: 10000   # validate each epoch on the first 10000 of the 33333 (CPU budget)
  gamma: 0.98
  threads: 1
