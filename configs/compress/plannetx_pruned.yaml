# The first two stages of the shipped plannetx_pruned: l1-structured pruning of PlanNetX's round 13
# (runs/plannetx_dagger13/best.pt, width 256) to 90 % of its policy
# parameters removed (core/learning/structured_prune.py), run by one command, each step's fine-tuning
# core/learning/train.py's loop in a resumable run folder under work_dir:
#   1. 4 pruning steps (widths 188, 138, 101, 74) on sampled data of the paper's distribution, with
#      fine-tuning between them (8 epochs in all);
#   2. fine-tuning of the width-74 model on all the data the parent was trained on (round 13 of
#      configs/train/plannetx.yaml: the closed-loop aggregations, the widened and the paper's data),
#      with the parent's loss (gamma, row term), loss-proportional sampling and a weight average, model
#      selection on the states the parent visits (val_pol), the widened and the paper's distribution
#      (3 epochs).
# Stages 3-7, DAgger rounds of the pruned model itself, are configs/compress/plannetx_pruned_ft{,2,3,4,5}.yaml;
# configs/train/plannetx_pruned.yaml runs the whole derivation (data, this file's round `prune`, the
# rounds, the export): `plannetx-ros recipe configs/train/plannetx_pruned.yaml`. This file alone:
#   plannetx-ros compress configs/compress/plannetx_pruned.yaml runs/plannetx_dagger13/best.pt \
#       runs/compress/plannetx_pruned_r13.pt
method: l1_structured
prune:
  - train_data: data/compress_ft/train
    val_data: data/compress/val
    target_removed: 0.9
    steps: 4
    epochs_per_step: 1
    final_epochs: 4
    lr: 3.0e-4
    lr_final_factor: 0.05
    batch_size: 256
    gamma: 0.8
    seed: 0
    threads: 2
    work_dir: runs/compress/plannetx_pruned_r13_stage1
  - train_data: data/dagger/d12_hard,data/dagger/d12_pol,data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
    val_data: data/dagger/val_pol,data/wide/val,data/paper/val
    max_val: 8000
    target_removed: 0.9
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
    work_dir: runs/compress/plannetx_pruned_r13_stage2
