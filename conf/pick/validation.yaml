# @package _global_
# How a run's executed weights are chosen (the train.members / pick keys, conf/train/default.yaml).
# This preset: the pick by validation trials (evaluate/pick.py, docs/encoders.md). The members
# are trained one by one (training seeds 10s .. 10s + 9 at train.seed=s); each member's
# best-validation weights and its weights at every 20th epoch are candidates, each run in the
# validation stream's first 20 trials; training stops at the first member with a candidate that
# succeeds in 18 of them, and the candidate with the most successes is executed. A run judged on
# validation trials takes the ones after these (evaluate.first_trial=20). 20 trials (10 before)
# were chosen on held-out validation trials (docs/findings.md, "Twenty trials a candidate").
train:
  members: 10
  pick: validation
  pick_every: 20
  pick_trials: 20
  pick_target: 18
