# @package _global_
# Paper Table II: closed-loop success over 20 trials on cup placing and case loading (14 runs).
#   python -m ssm_imitation +experiment=table2 [hydra/launcher=local_parallel]
#   python tools/sweep_report.py multirun/<date>
# Rows are conf/experiment/table2_row/*: the paper's four, LSTM, and the two blind calibration
# baselines (replay_demo, replay_mean), which the benchmark must fail. The 4x row retrains the same
# (deterministic, same seed) Mamba and runs it at 25 ms.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment/table2_row: transformer_full_lpf,transformer_w20_lpf,mamba_w20,mamba_w20_4x,lstm_w20,replay_demo,replay_mean
      task: cup_placing,case_loading
