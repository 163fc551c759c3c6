# @package _global_
# Table II row: lstm, the configuration the selection protocol chose (+experiment=select; docs/results/selection.md
# "Closed-loop robustness"): hidden 100, dropout 0.25, robust=all.
defaults:
  - /model: lstm
  - override /window: w20
  - override /robust: all
model:
  hidden: 100
  dropout: 0.25
