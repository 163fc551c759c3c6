# @package _global_
# Paper scale (the defaults): 24 demos, 18 train / 6 test, 20 closed-loop trials.
sweep_scale:
  seeds: [0, 1, 2]   # training seeds of the studies (experiment/table2, paper)
  scenes: [varied, fixed]  # the scenes of the studies' Table II: the default, and the paper's
  tasks: [cup_placing, case_loading]  # the object tasks of the paper study (Table II, the execution effects)
  updown_tasks: [up_down_repetitive, up_down_twice]  # the tasks of its Table I
  gmlp_n_train: 16  # training demos of the gated-MLP analysis (the paper: 16 train / 8 test)
