# @package _global_
# Table II row: lstm, the configuration the selection protocol chose on validation trials
# (+experiment=select, docs/results/selection.md): the paper's LSTM at twice its width (hidden
# 100), dropout 0.25, the paper's absolute targets.
defaults:
  - /model: lstm
  - override /window: w20
model:
  hidden: 100
