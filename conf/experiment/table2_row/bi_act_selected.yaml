# @package _global_
# Table II row: Bi-ACT's policy, proprioceptive: the whole-episode Transformer with absolute targets
# over chunks and temporal ensembling (objective=chunk), as the selection protocol chose it
# (+experiment=select, its bi_act block; docs/results/selection.md): d_model 32, dropout 0,
# chunks of 10 periods.
defaults:
  - /model: transformer
  - override /window: full
  - override /objective: chunk
model:
  d_model: 32
  dropout: 0.0
objective:
  chunk: 10
