# @package _global_
# Table I row: Mamba, w=20: chunks of 20 steps with carried state.
defaults:
  - /model: mamba
  - override /window: w20
