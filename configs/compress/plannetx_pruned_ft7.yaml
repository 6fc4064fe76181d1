# The seventh DAgger round (from dagger6's model): the pruned model drives the scenario kinds from
# perturbed starts, the MPC labels every visited problem (dpr13g_pol, dpr13g_hard and dpr13g_tk, the
# training kinds close_follow and noisy_follow: counted twice); with plannetx's aggregations of those
# kinds (d13_cf, d14_cf, d14_nf), 2 epochs on them, the earlier rounds' and all the data before, with
# plannetx_pruned_ft6.yaml's options
# otherwise. This run removes nothing more and only fine-tunes.
# Run by configs/train/plannetx_pruned.yaml (the whole derivation of the shipped plannetx_pruned:
# `plannetx-ros recipe configs/train/plannetx_pruned.yaml`), round dagger7:
#   plannetx-ros compress configs/compress/plannetx_pruned_ft7.yaml runs/compress/plannetx_pruned_r13_ft6.pt \
#       runs/compress/plannetx_pruned_r13_ft7.pt
# after that round's aggregations (the recipe's lines).
method: l1_structured
prune:
  train_data: data/dagger/dpr13g_tk,data/dagger/dpr13g_hard,data/dagger/dpr13g_pol,data/dagger/dpr13g_tk,data/dagger/dpr13g_hard,data/dagger/dpr13g_pol,data/dagger/d14_nf,data/dagger/d14_cf,data/dagger/d13_cf,data/dagger/dpr13f_hard,data/dagger/dpr13f_pol,data/dagger/dpr13e_hard,data/dagger/dpr13e_pol,data/dagger/dpr13d_hard,data/dagger/dpr13d_pol,data/dagger/dpr13c_hard,data/dagger/dpr13c_pol,data/dagger/dpr13b_hard,data/dagger/dpr13b_pol,data/dagger/dpr13_hard,data/dagger/dpr13_pol,data/dagger/d13_hard,data/dagger/d13_pol,data/dagger/d12_hard,data/dagger/d12_pol,data/dagger/d11_hard,data/dagger/d11_pol,data/dagger/d10_hard,data/dagger/d10_pol,data/dagger/d9_hard,data/dagger/d9_pol,data/dagger/d7_hard,data/dagger/d7_pol,data/dagger/d6_hard,data/dagger/d6_pol,data/dagger/d5_hard,data/dagger/d5_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol,data/dagger/d1b_mix,data/dagger/d0_pol,data/dagger/d0_mpc,data/wide/train,data/paper/train,data/paper/train
  val_data: data/dagger/val_pol,data/wide/val,data/paper/val
  max_val: 8000
  target_removed: 0.9
  steps: 1
  epochs_per_step: 0
  final_epochs: 2
  lr: 1.0e-4
  lr_final_factor: 0.06
  batch_size: 256
  gamma: 0.8
  ema: 0.999
  sampling: loss
  sampling_mix: 0.3
  w_violation: 1.0
  seed: 8
  threads: 2
  work_dir: runs/compress/plannetx_pruned_ft7_steps_r13
