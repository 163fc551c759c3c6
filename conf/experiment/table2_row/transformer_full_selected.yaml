# @package _global_
# Table II row: transformer full, the configuration the selection protocol chose (+experiment=select; README,
# "Closed-loop robustness"). The values are those of multirun/select's report.
defaults:
  - /model: transformer
  - override /window: full
