# @package _global_
# Table II row: Transformer, w=T, with the paper's 0.3 s low-pass on the policy output.
defaults:
  - /model: transformer
  - override /window: full
evaluate:
  lpf_tau: 0.3
