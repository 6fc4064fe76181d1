# FP16 weights and activations of the shipped PlanNetX's policy (core/learning/quantize.py).
#   plannetx-ros compress configs/compress/plannetx_fp16.yaml plannetx_ros/models/plannetx.pt \
#       plannetx_ros/models/plannetx_fp16.pt
method: fp16
quantize:
  eval_data: data/compress/test
