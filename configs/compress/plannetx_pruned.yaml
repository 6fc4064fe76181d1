# l1-structured pruning of the shipped PlanNetX to 90 % of its policy parameters removed, with
# fine-tuning between the steps (core/learning/structured_prune.py; each step's fine-tuning is
# core/learning/train.py's loop, a resumable run folder under work_dir). The fine-tuning data are
# the closed-loop data the parent was trained on (configs/train/plannetx.yaml: the states the policy
# and the MPC visit, labelled by the MPC), the latest aggregation rounds first, capped at 40 000
# instances, with the parent's row term of the loss and a weight average over ~100 steps; model selection on the
# states the policy visits (val_pol) and the widened distribution. About 10 min of one core.
# Reproduce the shipped artefact (the data: the recipe in configs/train/plannetx.yaml):
#   plannetx-ros compress configs/compress/plannetx_pruned.yaml plannetx_ros/models/plannetx.pt \
#       plannetx_ros/models/plannetx_pruned.pt
method: l1_structured
prune:
  train_data: data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train
  val_data: data/dagger/val_pol,data/wide/val,data/paper/val
  max_train: 40000
  max_val: 8000
  target_removed: 0.9
  steps: 3
  epochs_per_step: 1
  final_epochs: 3
  lr: 3.0e-4
  lr_final_factor: 0.05
  batch_size: 256
  ema: 0.99
  w_violation: 1.0
  seed: 0
  threads: 1
  time_budget_s: 3600
  work_dir: runs/compress/plannetx_pruned_steps
