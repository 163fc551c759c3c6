# @package _global_
# Table II row: Transformer, w=20, with the paper's 0.3 s low-pass on the policy output.
defaults:
  - /model: transformer
  - override /window: w20
evaluate:
  lpf_tau: 0.3
