# A measured variant of plannetx_pruned, not shipped (BENCHMARKS.md, Compression): the same two
# stages as configs/compress/plannetx_pruned.yaml with 80 % of the policy parameters removed in 3
# pruning steps instead of 90 % in 4: how much of the pruned model's closed-loop gap is its width.
#   plannetx-ros compress configs/compress/plannetx_pruned80.yaml plannetx_ros/models/plannetx.pt \
#       runs/compress/plannetx_pruned80_r13.pt
method: l1_structured
prune:
  - train_data: data/compress_ft/train
    val_data: data/compress/val
    target_removed: 0.8
    steps: 3
    epochs_per_step: 1
    final_epochs: 4
    lr: 3.0e-4
    lr_final_factor: 0.05
    batch_size: 256
    gamma: 0.8
    seed: 0
    threads: 2
    work_dir: runs/compress/plannetx_pruned80_r13_stage1
  - train_data: data/dagger/d12_hard,data/dagger/d12_pol,data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
    val_data: data/dagger/val_pol,data/wide/val,data/paper/val
    max_val: 8000
    target_removed: 0.8
    steps: 1
    epochs_per_step: 0
    final_epochs: 3
    lr: 1.0e-4
    lr_final_factor: 0.03
    batch_size: 256
    gamma: 0.8
    ema: 0.999
    sampling: loss
    sampling_mix: 0.3
    w_violation: 1.0
    seed: 1
    threads: 2
    work_dir: runs/compress/plannetx_pruned80_r13_stage2
