# @package _global_
# Table I row: Mamba (the paper's configuration), w=20: chunks of 20 steps with carried state.
defaults:
  - /model: mamba_paper
  - override /window: w20
  - override /pick: none  # Table I is offline: one encoder, the paper's training
