# INT8 with quantization-aware fine-tuning of every linear layer of the policy (fake-quantized
# weights and activations, per-channel weight scales, the quantization grid calibrated on calib_data
# first and then held fixed; train.train's loop, 2 epochs on 10 000 instances of the closed-loop data
# the parent was trained on, with its row term of the loss), then conversion: the QAT counterpart of
# plannetx_int8_all.yaml (the same layers in int8 after post-training calibration only).
#   plannetx-ros compress configs/compress/plannetx_int8_qat.yaml plannetx_ros/models/plannetx.pt \
#       runs/compress/plannetx_int8_qat.pt
method: int8
quantize:
  calib_data: data/compress/val
  calib_samples: 2000
  eval_data: data/compress/test
  float_layers: []
  per_channel: true
  observer: minmax
  engine: x86
  reduce_range: true
  qat_epochs: 2
  qat_train_data: data/dagger/d3_pol,data/dagger/d2_pol,data/dagger/d1_pol
  qat_max_train: 10000
  qat_lr: 5.0e-5
  w_violation: 1.0
  batch_size: 256
  seed: 0
  threads: 1
