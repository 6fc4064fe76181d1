# PlanNetX (control-trajectory loss L^u, the ablation). Width 256 instead of the paper's 512: ~4x cheaper per
# step, which is what the 0.5 ms planning-time target and the 2-core CPU training budget need.
train:
  model: plannetx_lu
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_lu
  width: 256
  depth: 3
  lr: 0.001
  lr_final_factor: 0.01
  batch_size: 128
  epochs: 40
  seed: 0
  gamma: 0.98
  threads: 1
