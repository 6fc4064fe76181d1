# INT8 static quantization of every linear layer of the policy (no float first/last layer): the
# variant with the paper's accuracy drop, for comparison with plannetx_int8.yaml.
#   plannetx-ros compress configs/compress/plannetx_int8_all.yaml plannetx_ros/models/plannetx.pt \
#       runs/compress/plannetx_int8_all.pt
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
  seed: 0
  threads: 1
