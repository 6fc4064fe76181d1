# The shipped plannetx_pruned: l1-structured pruning of the shipped PlanNetX to 90 % of its policy
# parameters removed (core/learning/structured_prune.py), in two stages run by one command, each
# step's fine-tuning core/learning/train.py's loop in a resumable run folder under work_dir:
#   1. 4 pruning steps (widths 188, 138, 101, 74) on sampled data of the paper's distribution, with
#      fine-tuning between them (8 epochs in all, at most 40 min);
#   2. fine-tuning of the width-74 model on the closed-loop data the parent was trained on
#      (configs/train/plannetx.yaml: the states the policy and the MPC visit, labelled by the MPC; the
#      latest aggregation rounds first, capped at 40 000 instances) with the parent's row term of the
#      loss and a weight average over ~100 steps, model selection on the states the policy visits
#      (val_pol) and the widened distribution (8 epochs, at most 40 min). Stage 2 alone is
#      configs/compress/plannetx_pruned_ft.yaml.
# The shipped artefact's parent is round 4 of configs/train/plannetx.yaml, kept as
# configs/train/init/plannetx_round4.pt (sha256 f784c1ac..., in the artefact's metadata); the shipped
# plannetx.pt is round 5. Reproduce it (data/dagger, data/wide: the recipe in configs/train/plannetx.yaml):
#   plannetx-ros dataset --out data/compress --train 20000 --val 5000 --test 5000 --overspeed
#   plannetx-ros dataset --out data/compress_ft --splits train --train 100000 --seed 7 --overspeed
#   plannetx-ros compress configs/compress/plannetx_pruned.yaml configs/train/init/plannetx_round4.pt \
#       plannetx_ros/models/plannetx_pruned.pt --overwrite
# (with plannetx_ros/models/plannetx.pt as the parent it derives the pruned model of the shipped one)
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
    seed: 0
    threads: 1
    time_budget_s: 2400
    work_dir: runs/compress/plannetx_pruned_stage1
  - train_data: data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train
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
    work_dir: runs/compress/plannetx_pruned_stage2
