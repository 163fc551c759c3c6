# @package _global_
# Smoke-run scale (`scale=quick`): 5 demos (3 train, 2 test, so a std), 5 epochs, 1 closed-loop
# trial. Everything still runs for real; about half a minute with cached demos.
collect:
  n_demos: 5
  n_train: 3
train:
  epochs: 5
evaluate:
  trials: 1
sweep_scale:
  seeds: [0]   # one training seed in the studies
  gmlp_n_train: 3  # training demos of the gated-MLP analysis (of the 5)
