# @package _global_
# Table II row: mamba, the configuration the selection protocol chose (+experiment=select; README,
# "Closed-loop robustness"). The values are those of multirun/select's report.
defaults:
  - /model: mamba
  - override /window: w20
