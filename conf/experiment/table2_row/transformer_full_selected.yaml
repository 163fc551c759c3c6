# @package _global_
# Table II row: transformer full, the configuration the selection protocol chose (+experiment=select,
# its transformer_full block; docs/results/selection.md): d_model 64, dropout 0.25, motion targets
# over 20-period chunks, with the paper's 0.3 s low-pass (as in the selection).
defaults:
  - /model: transformer
  - override /window: full
  - override /objective: motion_chunk
model:
  d_model: 64
  dropout: 0.25
evaluate:
  lpf_tau: 0.3
