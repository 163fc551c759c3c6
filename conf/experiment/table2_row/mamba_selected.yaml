# @package _global_
# Table II row: mamba, the configuration chosen on validation trials (docs/findings.md, "What was
# tried"): model=mamba (the paper's at d_model 32 without the output dropout, robust=none) with its
# default target, motion over 20-period chunks.
defaults:
  - /model: mamba
  - override /window: w20
