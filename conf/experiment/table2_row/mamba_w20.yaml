# @package _global_
# Table II row: Mamba, w=20, no filter.
defaults:
  - /model: mamba
  - override /window: w20
