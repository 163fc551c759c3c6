# @package _global_
# Table II row: mamba, the configuration the selection protocol chose (+experiment=select; docs/results/selection.md
# "Closed-loop robustness"): model=mamba (the paper's at d_model 32 without the output
# dropout), robust=none.
defaults:
  - /model: mamba
  - override /window: w20
