# @package _global_
# Table I row: Transformer, w=T: whole episodes.
defaults:
  - /model: transformer
  - override /window: full
