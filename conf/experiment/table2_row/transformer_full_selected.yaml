# @package _global_
# Table II row: transformer full, d_model 64, dropout 0 (the earlier protocol's choice) with the
# target chosen for the windowed Transformer (motion targets over 20-period chunks; its own block of
# +experiment=select was not run to the end, docs/findings.md), with the paper's 0.3 s low-pass.
defaults:
  - /model: transformer
  - override /window: full
  - override /objective: motion_chunk
model:
  d_model: 64
  dropout: 0.0
evaluate:
  lpf_tau: 0.3
