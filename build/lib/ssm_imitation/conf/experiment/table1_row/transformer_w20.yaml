# @package _global_
# Table I row: Transformer, w=20: attends to the last 20 steps.
defaults:
  - /model: transformer
  - override /window: w20
