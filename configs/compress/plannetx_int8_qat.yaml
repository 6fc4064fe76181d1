# INT8 with quantization-aware fine-tuning of every layer (fake-quantized weights and activations,
# 2 epochs on 100 000 instances, L^x loss, observers frozen in the last epoch), then conversion.
#   plannetx-ros dataset --out data/compress_ft --splits train --train 100000 --seed 7 --overspeed
#   plannetx-ros compress configs/compress/plannetx_int8_qat.yaml plannetx_ros/models/plannetx.pt \
#       runs/compress/plannetx_int8_qat.pt
method: int8
quantize:
  calib_data: data/compress/val
  calib_samples: 2000
  eval_data: data/compress/test
  float_layers: []
  per_channel: true
  engine: x86
  reduce_range: true
  qat_epochs: 2
  qat_train_data: data/compress_ft/train
  qat_lr: 5.0e-5
  batch_size: 256
  seed: 0
  threads: 1
