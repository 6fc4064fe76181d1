# PlanNetX with the box projection (models.PlanNetX.project: every control clamped so the next
# state keeps a, j in the OCP's boxes; the jerk box then always holds). One short epoch at a
# small learning rate from configs/train/archive/plannetx_ft7.yaml's result, trained with the projection on.
# Run 2026-12-15 10:07 with the projection of that time (which also clamped v >= 0): test trajectory
# MSE 0.0159 vs 0.0136 without, so not shipped; the speed clamp was then removed (see README).
train:
  init_from: runs/plannetx_500k_ft7/best.pt
  model: plannetx
  train_data: data/expert/train
  val_data: data/expert/val
  test_data: data/expert/test
  out: runs/plannetx_ft8_project
  width: 256
  depth: 3
  lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
  project: true
  lr: 0.000005
  lr_final_factor: 0.2
  batch_size: 256
  epochs: 1
  max_train: 200000
  seed: 1
  max_val: 10000
  gamma: 0.98
  threads: 2
  time_budget_s: 900
