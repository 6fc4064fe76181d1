# Recipe of the shipped `plannetx_pruned` (l1-structured pruning of `plannetx`'s round 13 to 90 % of its
# policy parameters removed, width 74; BENCHMARKS.md, Compression). The file is the whole derivation;
# from a clean clone:
#
#   .venv/bin/plannetx-ros recipe configs/train/plannetx_pruned.yaml --dry-run     # the steps and their state
#   .venv/bin/plannetx-ros recipe configs/train/plannetx_pruned.yaml --overwrite   # run them
#
# Its source is round 13 of configs/train/plannetx.yaml, runs/plannetx_dagger13/best.pt (SHA-256
# 2be77597..., width 256; it was the shipped plannetx_ros/models/plannetx.pt when it was pruned, and the
# artefacts' records name that path: the same bytes), whose data it fine-tunes on (`requires`: the
# datasets and aggregations of that recipe, not its export). Each round is one `plannetx-ros compress` run of a recipe in configs/compress/
# (their headers say what each does):
#   prune      configs/compress/plannetx_pruned.yaml: 4 pruning steps on sampled paper-distribution data,
#              then 3 epochs on all the data of the parent's last round;
#   dagger1-8  configs/compress/plannetx_pruned_ft{,2,3,4,5,6,7,8}.yaml: a DAgger round of the pruned model
#              each (it drives the scenario kinds from perturbed starts, the MPC labels every visited
#              problem), 2 epochs on its own states (twice), the earlier rounds' and all the data before;
#              dagger7 adds the training kinds close_follow and noisy_follow; dagger8 trains on plannetx's
#              aggregations of rounds 16 and 18 in place of the earlier rounds' (`requires`: their steps).
# The aggregation dpr13b_* was collected with the then-shipped plannetx_ros/models/plannetx_pruned.pt,
# the same weights as runs/compress/plannetx_pruned_r13_ft.pt (state_dicts equal); its manifest names
# the latter, as this recipe does.
requires: configs/train/plannetx.yaml
datasets:
  # stage 1's fine-tuning and validation data (the paper's distribution with over-speed starts)
  - {out: data/compress, train: 20000, val: 5000, test: 5000, overspeed: true}
  - {out: data/compress_ft, splits: train, train: 100000, seed: 7, overspeed: true}
rounds:
  - name: prune       # stages 1 and 2: pruning on sampled data, then the parent's data
    compress: {recipe: configs/compress/plannetx_pruned.yaml, checkpoint: runs/plannetx_dagger13/best.pt,
               out: runs/compress/plannetx_pruned_r13.pt}
  - name: dagger1     # the pruned model on its own states
    aggregate:
      - {out: data/dagger/dpr13_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13.pt,
         n_per_kind: 100, seed: 2800000, beta: 0, rng_seed: 28, workers: 2}
      - {out: data/dagger/dpr13_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 2900000, beta: 0, rng_seed: 29, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft.yaml, checkpoint: runs/compress/plannetx_pruned_r13.pt,
               out: runs/compress/plannetx_pruned_r13_ft.pt}
  - name: dagger2     # dagger1's model on its own states
    aggregate:
      - {out: data/dagger/dpr13b_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft.pt,
         n_per_kind: 100, seed: 3000000, beta: 0, rng_seed: 30, workers: 2}
      - {out: data/dagger/dpr13b_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 3100000, beta: 0, rng_seed: 31, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft2.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft.pt,
               out: runs/compress/plannetx_pruned_r13_ft2.pt}
  - name: dagger3     # dagger2's model on its own states; plannetx's round-14 aggregation (d13_*, a step of
    # configs/train/plannetx.yaml, which this recipe requires) joins the data
    aggregate:
      - {out: data/dagger/dpr13c_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft2.pt,
         n_per_kind: 100, seed: 3200000, beta: 0, rng_seed: 32, workers: 2}
      - {out: data/dagger/dpr13c_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft2.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 3300000, beta: 0, rng_seed: 33, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft3.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft2.pt,
               out: runs/compress/plannetx_pruned_r13_ft3.pt}
  - name: dagger4     # dagger3's model on its own states
    aggregate:
      - {out: data/dagger/dpr13d_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft3.pt,
         n_per_kind: 100, seed: 3400000, beta: 0, rng_seed: 34, workers: 2}
      - {out: data/dagger/dpr13d_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft3.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 3500000, beta: 0, rng_seed: 35, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft4.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft3.pt,
               out: runs/compress/plannetx_pruned_r13_ft4.pt}
  - name: dagger5     # dagger4's model on its own states
    aggregate:
      - {out: data/dagger/dpr13e_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft4.pt,
         n_per_kind: 100, seed: 3600000, beta: 0, rng_seed: 36, workers: 2}
      - {out: data/dagger/dpr13e_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft4.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 3700000, beta: 0, rng_seed: 37, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft5.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft4.pt,
               out: runs/compress/plannetx_pruned_r13_ft5.pt}
  - name: dagger6     # dagger5's model on its own states
    aggregate:
      - {out: data/dagger/dpr13f_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft5.pt,
         n_per_kind: 100, seed: 3800000, beta: 0, rng_seed: 38, workers: 2}
      - {out: data/dagger/dpr13f_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft5.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 3900000, beta: 0, rng_seed: 39, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft6.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft5.pt,
               out: runs/compress/plannetx_pruned_r13_ft6.pt}
  - name: dagger7     # dagger6's model on its own states and in the training kinds close_follow and noisy_follow;
    # plannetx's aggregations of those kinds (d13_cf, d14_cf, d14_nf: round 15 of configs/train/plannetx.yaml) join
    aggregate:
      - {out: data/dagger/dpr13g_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft6.pt,
         n_per_kind: 100, seed: 4500000, beta: 0, rng_seed: 45, workers: 2}
      - {out: data/dagger/dpr13g_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft6.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 150, seed: 4600000, beta: 0, rng_seed: 46, workers: 2}
      - {out: data/dagger/dpr13g_tk, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft6.pt,
         kinds: "close_follow,noisy_follow", n_per_kind: 300, seed: 4700000, beta: 0, rng_seed: 47, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft7.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft6.pt,
               out: runs/compress/plannetx_pruned_r13_ft7.pt}
  - name: dagger8     # dagger7's model on its own states (the training kinds among them); with plannetx's
    # aggregations of rounds 16 and 18 (the states of its models) in place of the earlier rounds'
    aggregate:
      - {out: data/dagger/dpr13h_pol, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft7.pt,
         n_per_kind: 200, seed: 8600000, beta: 0, rng_seed: 86, workers: 2}
      - {out: data/dagger/dpr13h_hard, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft7.pt,
         kinds: "close_start,cut_out,cut_in,multi_cut_in,speed_limit_up,over_limit,speed_limit_low,speed_limit_down",
         n_per_kind: 200, seed: 8700000, beta: 0, rng_seed: 87, workers: 2}
      - {out: data/dagger/dpr13h_tk, policy: plannetx, checkpoint: runs/compress/plannetx_pruned_r13_ft7.pt,
         kinds: "close_follow,noisy_follow", n_per_kind: 400, seed: 8800000, beta: 0, rng_seed: 88, workers: 2}
    compress: {recipe: configs/compress/plannetx_pruned_ft8.yaml, checkpoint: runs/compress/plannetx_pruned_r13_ft7.pt,
               out: runs/compress/plannetx_pruned_r13_ft8.pt}
export: plannetx_ros/models/plannetx_pruned.pt
