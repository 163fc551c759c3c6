# @package _global_
# Table II row: transformer w20, the configuration the selection protocol chose (+experiment=select; docs/results/selection.md
# "Closed-loop robustness"): d_model 64, dropout 0, robust=all, with the paper's 0.3 s low-pass (as in the selection).
defaults:
  - /model: transformer
  - override /window: w20
  - override /robust: all
model:
  d_model: 64
  dropout: 0.0
evaluate:
  lpf_tau: 0.3
