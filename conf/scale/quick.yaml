# @package _global_
# Smoke-run scale (`scale=quick`): 5 demos (3 train, 2 test, so a std), 5 epochs, 1 closed-loop
# trial (and a pick's one per member's best weights), the loop's channel gains probed at the first
# step of each test demo and its spectral radius only where a demo is longer than 200 steps.
# Everything still runs for real; about half a minute with cached demos.
collect:
  n_demos: 5
  n_train: 3
train:
  epochs: 5
  pick_every: null  # a pick (pick=validation) takes each member's best weights, in one validation trial each,
  pick_target: null  #   and trains every member
  pick_trials: 1
evaluate:
  trials: 1
  stability_every: 200  # loop-gain probes every 20 s of demo (a whole-episode Transformer's radius takes ~10 s)
sweep_scale:
  seeds: [0]   # one training seed in the studies
  scenes: [varied]  # Table II on the default scene only
  tasks: [cup_placing]  # one object task in the paper study
  updown_tasks: [up_down_twice]  # one up-down task in its Table I
  gmlp_n_train: 3  # training demos of the gated-MLP analysis (of the 5)
