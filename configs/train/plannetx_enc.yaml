# Recipe of the shipped `plannetx_enc`: PlanNetXEnc (self-attention encoder over the stages, state-trajectory loss L^x, look-ahead), trained for closed loop by one DAgger round.
#
#   .venv/bin/plannetx-ros recipe configs/train/plannetx_enc.yaml --dry-run     # the steps and their state
#   .venv/bin/plannetx-ros recipe configs/train/plannetx_enc.yaml --overwrite   # run them
#
# It needs the data of configs/train/plannetx.yaml (`requires`: its datasets, aggregations and runs are
# steps of this recipe too, done ones are skipped). Starting point: `configs/train/init/plannetx_enc_paper.pt`
# (+ .json), the paper-distribution model shipped before this round; it is NOT made by this recipe
# (its JSON records its train_config: a run on a `data/expert` folder of paper-distribution instances
# that is no longer kept; configs/train/archive/ holds the older recipes). The round drives the
# synthetic scenario kinds with that model (its own states, seeds away from the benchmark suite's and
# from plannetx's rounds), labels them with the MPC and fine-tunes on them (twice), on plannetx's
# last two aggregations and on the widened sampled data, with the settings that worked for plannetx
# (EMA of the weights, loss-proportional sampling, a low learning rate).
requires: configs/train/plannetx.yaml
rounds:
  - name: round1
    aggregate:
      - {out: data/dagger/plannetx_enc_d0_pol, policy: plannetx_enc, checkpoint: configs/train/init/plannetx_enc_paper.pt,
         n_per_kind: 60, seed: 800000, beta: 0, rng_seed: 80, workers: 2}
    train:
      init_from: configs/train/init/plannetx_enc_paper.pt
      model: plannetx_enc
      # its own states twice, then plannetx's latest rounds and the widened data: the first 100 000 (CPU budget)
      train_data: data/dagger/plannetx_enc_d0_pol,data/dagger/plannetx_enc_d0_pol,data/dagger/d4_pol,data/dagger/d3_pol,data/wide/train
      max_train: 100000
      val_data: data/paper/val,data/wide/val,data/dagger/val_pol
      test_data: data/wide/test
      out: runs/plannetx_enc_dagger1
      width: 256
      depth: 3
      project: true
      w_violation: 1.0
      emb: 32
      heads: 4
      layers: 3
      lookahead: [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30]
      lr: 0.0001
      lr_final_factor: 0.03
      batch_size: 256
      epochs: 2
      seed: 10
      gamma: 0.98
      threads: 1
      time_budget_s: 1200   # stop after the first epoch if it took longer (shared machine)
      ema: 0.999
      sampling: loss
      sampling_mix: 0.3
export: plannetx_ros/models/plannetx_enc.pt
