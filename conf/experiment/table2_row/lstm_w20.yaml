# @package _global_
# Table II row (not in the paper's table): LSTM, w=20, no filter.
defaults:
  - /model: lstm
  - override /window: w20
