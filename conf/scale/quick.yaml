# @package _global_
# Smoke-run scale (`scale=quick`): 5 demos (3 train, 2 test, so a std), 10 epochs, 2 closed-loop
# trials. Everything still runs for real; about half a minute with cached demos.
collect:
  n_demos: 5
  n_train: 3
train:
  epochs: 10
evaluate:
  trials: 2
sweep_scale:
  seeds: [0]   # one training seed in the studies
  gmlp_n_train: 3  # training demos of the gated-MLP analysis (of the 5)
