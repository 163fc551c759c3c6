# @package _global_
# Execution-effect row: Transformer, w=T, without the low-pass filter (the paper's Table II rows have it).
defaults:
  - /model: transformer
  - override /window: full
