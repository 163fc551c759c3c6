# @package _global_
# Paper Table II over training seeds (docs/results/paper.md): closed-loop success over 20
# test trials on cup placing and case loading, per training seed (train.seed, sweep_scale.seeds:
# 0, 1, 2), for the paper's configurations (rows table2_row/mamba_w20, mamba_w20_4x,
# transformer_full_lpf, transformer_w20_lpf; and LSTM), the configurations the selection protocol
# chose (*_selected) and the blind calibration baselines (replay_demo, replay_mean). The demos and
# the test trials are the same for every seed; the 4x row retrains the same Mamba and runs it at
# 25 ms; the blind baselines train nothing and run once. 58 runs: the Table II blocks of
# +experiment=paper, in its sweep folder (what one of them ran, the other does not run again):
#   python -m ssm_imitation +experiment=table2 hydra/launcher=local_parallel
#   python -m ssm_imitation.report multirun/paper
defaults:
  - paper
  - _self_
study:
  only: [table2_paper, table2_selected, table2_baselines]
