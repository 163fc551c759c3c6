# @package _global_
# Table II calibration row: blind replay of the time-normalised mean demonstration (model=replay_mean).
defaults:
  - /model: replay_mean
  - override /window: w20
