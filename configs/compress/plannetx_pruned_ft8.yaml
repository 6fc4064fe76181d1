# The eighth DAgger round (from dagger7's model): the pruned model drives the scenario kinds from
# perturbed starts, the MPC labels every visited problem (dpr13h_pol, dpr13h_hard and dpr13h_tk, the
# training kinds close_follow and noisy_follow; each counted twice); with the aggregations of
# plannetx's rounds 16 and 18 (round 18's train_data less the second copy of da16_nf), 2 epochs with
# plannetx_pruned_ft7.yaml's options otherwise; validation on average16's own states (val_pola16).
# The earlier rounds' aggregations are left out: they hold the states of earlier, worse policies
# (plannetx's round 16 dropped them the same way). This run removes nothing more and only fine-tunes.
# Run by configs/train/plannetx_pruned.yaml (the whole derivation of the shipped plannetx_pruned:
# `plannetx-ros recipe configs/train/plannetx_pruned.yaml`), round dagger8:
#   plannetx-ros compress configs/compress/plannetx_pruned_ft8.yaml runs/compress/plannetx_pruned_r13_ft7.pt \
#       runs/compress/plannetx_pruned_r13_ft8.pt
# after that round's aggregations (the recipe's lines).
method: l1_structured
prune:
  train_data: data/dagger/dpr13h_tk,data/dagger/dpr13h_hard,data/dagger/dpr13h_pol,data/dagger/dpr13h_tk,data/dagger/dpr13h_hard,data/dagger/dpr13h_pol,data/dagger/da16_pol,data/dagger/da16_hard,data/dagger/da16_nf,data/dagger/da16_cf,data/dagger/d16_pol,data/dagger/d16_nf,data/dagger/d16_sg,data/dagger/d15_nfb,data/dagger/d15_cfb,data/dagger/d15_hardb,data/dagger/d15_mpc,data/wide/train,data/paper/train,data/paper2/train
  val_data: data/dagger/val_pola16,data/wide/val,data/paper/val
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
  seed: 9
  threads: 2
  work_dir: runs/compress/plannetx_pruned_ft8_steps_r13
