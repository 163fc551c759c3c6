# @package _global_
# Table II calibration row: blind replay by the clock of one training demonstration (model=replay).
defaults:
  - /model: replay
  - override /window: w20
