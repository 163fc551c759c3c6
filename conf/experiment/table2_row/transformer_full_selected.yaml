# @package _global_
# Table II row: transformer full, the configuration the selection protocol chose (+experiment=select; README,
# "Closed-loop robustness"): dropout 0, robust=all, with the paper's 0.3 s low-pass (as in the selection).
defaults:
  - /model: transformer
  - override /window: full
  - override /robust: all
model:
  dropout: 0.0
evaluate:
  lpf_tau: 0.3
