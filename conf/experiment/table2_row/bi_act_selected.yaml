# @package _global_
# Table II row: Bi-ACT's policy, proprioceptive: the whole-episode Transformer with absolute targets over
# chunks and temporal ensembling, the configuration the selection protocol chose (+experiment=select).
defaults:
  - /model: transformer
  - override /window: full
  - override /objective: chunk
