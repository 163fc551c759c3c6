# @package _global_
# Paper Fig. "RMSE of fixed A matrices": Mamba w=20 with A fixed at geometric sequences from
# -0.1, -0.5, -2.5, -12.5 (ratio 0.4), against A learned (initial -1).
#   python -m ssm_imitation +experiment=a_sweep
defaults:
  - /model: mamba
  - override /window: w20
  - override /task: cup_placing
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      a_init: fixed_0.1,fixed_0.5,fixed_2.5,fixed_12.5,learned
