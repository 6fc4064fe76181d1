# PlanNetX (control-trajectory loss L^u, the ablation). Width 256 instead of the paper's 512: ~4x cheaper per
# step, which is what the 0.5 ms planning-time target and the 2-core CPU training budget need.
train:
  model: plannetx_lu
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_lu_100k
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]   # the same network as plannetx
  lr: 0.001
  lr_final_factor: 0.01
  batch_size: 128
  epochs: 8
  seed: 0
  max_val: 10000   # validate each epoch on the first 10000 of the 33333 (CPU budget)
  gamma: 0.98
  threads: 1
