# @package _global_
# Paper Fig. "with and without gMLP": Mamba w=20, gated MLP off/on over SSM dimensions, on cup
# placing with 16 training and 8 test demos (as the paper; a collection of its own).
#   python -m ssm_imitation +experiment=gmlp
defaults:
  - /model: mamba
  - override /window: w20
  - override /task: cup_placing
collect:
  n_train: 16
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model.gmlp: false,true
      model.d_state: 2,4,6,8
