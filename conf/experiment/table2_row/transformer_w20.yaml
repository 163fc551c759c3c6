# @package _global_
# Execution-effect row: Transformer, w=20, without the low-pass filter (the paper's Table II rows have it).
defaults:
  - /model: transformer
  - override /window: w20
