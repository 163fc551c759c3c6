# @package _global_
# Paper Fig. "Loss curves for different SSM dimensionalities": Mamba w=20 over d_state.
#   python -m ssm_imitation +experiment=state_dim   (loss_curve.csv of each run)
defaults:
  - /model: mamba
  - override /window: w20
  - override /task: cup_placing
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model.d_state: 1,2,4,8,16
