# A candidate third stage, measured and not shipped (BENCHMARKS.md, Compression): 2 more epochs of the
# shipped pruned model on closed-loop (data/dagger/d3_pol, d2_pol) and paper-distribution instances,
# model selection on val_pol and the paper's validation split. Open loop 0.206 (shipped 1.09),
# closed loop 0.963 m (shipped 0.984 m), but 18 collision events on the CommonRoad files (shipped 4).
#   plannetx-ros compress configs/compress/plannetx_pruned_mix.yaml plannetx_ros/models/plannetx_pruned.pt \
#       runs/compress/plannetx_pruned_mix.pt
method: l1_structured
prune:
  train_data: data/dagger/d3_pol,data/dagger/d2_pol,data/paper/train
  val_data: data/dagger/val_pol,data/paper/val
  max_train: 80000
  max_val: 8000
  target_removed: 0.9
  steps: 1
  epochs_per_step: 0
  final_epochs: 2
  lr: 5.0e-5
  lr_final_factor: 0.1
  batch_size: 256
  ema: 0.99
  w_violation: 1.0
  seed: 3
  threads: 1
  time_budget_s: 1200
  work_dir: runs/compress/plannetx_pruned_mix_steps
