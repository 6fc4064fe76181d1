# l1-structured pruning of the shipped PlanNetX to 90 % of its policy parameters removed, with
# fine-tuning between the steps (core/learning/structured_prune.py); 8 epochs of fine-tuning in all,
# at most 40 min (longer fine-tuning, e.g. final_epochs: 12, closes more of the gap to the unpruned
# model). Reproduce the shipped artefact:
#   plannetx-ros dataset --out data/compress --train 20000 --val 5000 --test 5000 --overspeed
#   plannetx-ros dataset --out data/compress_ft --splits train --train 100000 --seed 7 --overspeed
#   plannetx-ros compress configs/compress/plannetx_pruned.yaml plannetx_ros/models/plannetx.pt \
#       plannetx_ros/models/plannetx_pruned.pt
method: l1_structured
prune:
  train_data: data/compress_ft/train
  val_data: data/compress/val
  target_removed: 0.9
  steps: 4
  epochs_per_step: 1
  final_epochs: 4
  lr: 3.0e-4
  lr_final_factor: 0.05
  batch_size: 256
  seed: 0
  threads: 1
  time_budget_s: 2400
