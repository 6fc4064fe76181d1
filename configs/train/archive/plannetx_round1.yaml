# Round 1 of the shipped `plannetx` (see configs/train/plannetx.yaml for the whole recipe): the
# paper-distribution model fine-tuned on sampled data plus the first closed-loop aggregation
# (DAgger) data, 3 epochs of a 6-epoch cosine schedule; its best.pt drives the second collection.
train:
  init_from: configs/train/init/plannetx_paper_1450k.pt
  model: plannetx
  train_data: data/paper/train,data/dagger/d0_pol,data/dagger/d0_pol,data/dagger/d0_mpc
  val_data: data/paper/val,data/dagger/val_pol
  test_data: data/paper/test
  out: runs/plannetx_dagger
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  project: true
  lr: 0.0002
  lr_final_factor: 0.02
  batch_size: 256
  epochs: 6
  stop_after: 3
  seed: 0
  gamma: 0.98
  threads: 2
  ema: 0.999
  sampling: loss
  sampling_mix: 0.3
