# @package _global_
# Table II row: Mamba (the paper's configuration), w=20, no filter.
defaults:
  - /model: mamba_paper
  - override /window: w20
