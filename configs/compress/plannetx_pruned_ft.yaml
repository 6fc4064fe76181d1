# Further fine-tuning of a pruned PlanNetX (the output of plannetx_pruned.yaml): the target is
# relative to the original model's parameters (kept in the pruned checkpoint's compression record),
# so this run removes nothing more and only fine-tunes (8 epochs at a lower rate, at most 40 min):
#   plannetx-ros compress configs/compress/plannetx_pruned_ft.yaml plannetx_ros/models/plannetx_pruned.pt \
#       runs/compress/plannetx_pruned_ft.pt
method: l1_structured
prune:
  train_data: data/compress_ft/train
  val_data: data/compress/val
  target_removed: 0.9
  steps: 1
  epochs_per_step: 0
  final_epochs: 8
  lr: 2.0e-4
  lr_final_factor: 0.02
  batch_size: 256
  seed: 1
  threads: 1
  time_budget_s: 2400
