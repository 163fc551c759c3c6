# @package _global_
# Table II row: Bi-ACT's policy, proprioceptive: the whole-episode Transformer with absolute targets
# over 20-period chunks and temporal ensembling (objective=chunk), d_model 64, dropout 0: the best of
# the bi_act block's validation runs that finished (docs/findings.md).
defaults:
  - /model: transformer
  - override /window: full
  - override /objective: chunk
model:
  d_model: 64
  dropout: 0.0
