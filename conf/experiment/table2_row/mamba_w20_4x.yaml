# @package _global_
# Table II row: Mamba (the paper's configuration), w=20, trained at 100 ms, executed at 25 ms ("4x speed").
defaults:
  - /model: mamba_paper
  - override /window: w20
evaluate:
  control_period: 0.025
