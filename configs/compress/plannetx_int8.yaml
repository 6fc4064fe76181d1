# INT8 post-training static quantization of the shipped PlanNetX's policy (core/learning/quantize.py):
# per-channel symmetric int8 weights, min-max activation observers calibrated on 2000 validation
# instances rolled out, first and last linear layer kept in float. Reproduce the shipped artefact:
#   plannetx-ros dataset --out data/compress --train 20000 --val 5000 --test 5000 --overspeed
#   plannetx-ros compress configs/compress/plannetx_int8.yaml plannetx_ros/models/plannetx.pt \
#       plannetx_ros/models/plannetx_int8.pt
method: int8
quantize:
  calib_data: data/compress/val
  calib_samples: 2000
  eval_data: data/compress/test
  float_layers: [first, last]
  per_channel: true
  observer: minmax
  engine: x86
  reduce_range: true
  qat_epochs: 0
  seed: 0
  threads: 1
