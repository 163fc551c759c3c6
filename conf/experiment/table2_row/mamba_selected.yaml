# @package _global_
# Table II row: mamba, the configuration the selection protocol chose on validation trials
# (+experiment=select, docs/results/selection.md): model=mamba (the paper's without the output
# dropout) with its default target, motion over 20-period chunks.
defaults:
  - /model: mamba
  - override /window: w20
