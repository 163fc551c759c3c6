# @package _global_
# Table II row: Mamba (the paper's configuration), w=20, with the paper's absolute targets: the literal reproduction.
defaults:
  - /model: mamba_paper
  - override /window: w20
  - override /objective: absolute
  - override /pick: none
