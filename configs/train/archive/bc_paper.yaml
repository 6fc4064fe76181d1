# BC baseline (squared loss on u0). Width 256 instead of the paper's 512: ~4x cheaper per
# step, which is what the 0.5 ms planning-time target and the 2-core CPU training budget need.
train:
  model: bc
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/bc_100k
  width: 256
  depth: 3
  lr: 0.001
  lr_final_factor: 0.01
  batch_size: 128
  epochs: 60
  seed: 0
  max_val: 10000   # validate each epoch on the first 10000 of the 33333 (CPU budget)
  gamma: 0.98
  threads: 1
