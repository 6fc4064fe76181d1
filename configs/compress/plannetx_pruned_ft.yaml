# Fine-tuning of a pruned PlanNetX (the output of an l1-structured pruning run) on the closed-loop
# data its parent was trained on (configs/train/plannetx.yaml: the states the policy and the MPC
# visit, labelled by the MPC; the latest aggregation rounds first, capped at 40 000 instances), with
# the parent's row term of the loss and a weight average over ~100 steps; model selection on the
# states the policy visits (val_pol) and the widened distribution. The target is relative to the
# original model's parameters (kept in the pruned checkpoint's compression record), so this run
# removes nothing more and only fine-tunes (about 40 min of one core):
#   plannetx-ros compress configs/compress/plannetx_pruned_ft.yaml PRUNED.pt OUT.pt
method: l1_structured
prune:
  train_data: data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train
  val_data: data/dagger/val_pol,data/wide/val,data/paper/val
  max_train: 40000
  max_val: 8000
  target_removed: 0.9
  steps: 1
  epochs_per_step: 0
  final_epochs: 8
  lr: 1.0e-4
  lr_final_factor: 0.03
  batch_size: 256
  ema: 0.99
  w_violation: 1.0
  seed: 1
  threads: 1
  time_budget_s: 2400
  work_dir: runs/compress/plannetx_pruned_ft_steps
