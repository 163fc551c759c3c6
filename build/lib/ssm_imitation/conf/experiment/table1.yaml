# @package _global_
# Paper Table I: offline RMSE of the four encoder rows on the four tasks (16 runs).
#   python -m ssm_imitation +experiment=table1 [hydra/launcher=local_parallel]
# Rows are conf/experiment/table1_row/*; each run also does its closed-loop stage unless
# `stages` is overridden, e.g. stages=[collect,train,evaluate_offline,report].
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment/table1_row: mamba_w20,transformer_full,transformer_w20,lstm_w20
      task: up_down_repetitive,up_down_twice,cup_placing,case_loading
