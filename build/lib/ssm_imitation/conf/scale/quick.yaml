# @package _global_
# Smoke-run scale: a few demos, a few epochs, a few trials. Everything still runs for real.
collect:
  n_demos: 4
  n_train: 3
train:
  epochs: 3
evaluate:
  trials: 2
