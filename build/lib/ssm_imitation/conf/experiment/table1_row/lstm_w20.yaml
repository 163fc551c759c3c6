# @package _global_
# Table I row: LSTM: chunks of 20 steps with carried state (as Mamba).
defaults:
  - /model: lstm
  - override /window: w20
