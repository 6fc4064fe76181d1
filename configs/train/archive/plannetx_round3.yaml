# Round 3 of the shipped `plannetx` (see configs/train/plannetx.yaml for the whole recipe): round 2's
# model on its own closed-loop states, with the row term of the loss; its best.pt drives the fourth
# collection.
train:
  init_from: runs/plannetx_dagger2/best.pt
  model: plannetx
  train_data: data/dagger/d2_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train
  max_train: 200000
  val_data: data/paper/val,data/wide/val,data/dagger/val_pol
  test_data: data/wide/test
  out: runs/plannetx_dagger3
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  project: true
  lr: 0.00005
  lr_final_factor: 0.02
  batch_size: 256
  epochs: 2
  w_violation: 1.0
  seed: 2
  gamma: 0.98
  threads: 2
  ema: 0.999
  sampling: loss
  sampling_mix: 0.3
