# @package _global_
# Closed-loop robustness measures, the same for every encoder (docs/configuration.md, "Closed-loop robustness measures"):
#   train.robust.input_noise_std  std of Gaussian noise on the normalised inputs in training passes
#                                 (not in validation, not at execution); 0 = off
#   train.robust.channel_dropout  chance that an input channel is hidden (set to the demos' mean) for
#                                 a whole training sequence; 0 = off
#   train.robust.self_feedback    a share of the training steps whose follower arm-angle inputs are the model's
#                                 own prediction of the step before (a second pass): it learns from its own
#                                 errors as the closed loop feeds them back; 0 = off
#   train.robust.output_margin    at execution, each command bounded to the fitting demos' [min, max]
#                                 widened by this share of its range; null = off
#   train.robust.input_clip       at execution, the normalised inputs clipped to +- this many stds; null = off
#   collect.operator.variation.perturbation.rate_hz   DART: demonstrations with pushes on the hand that
#                                 the operator corrects (pushes per second of free motion); 0 = off
# This preset: Every measure together: noise, dropout, bounded execution and DART demonstrations.
train:
  robust:
    input_noise_std: 0.1
    self_feedback: 0.5
    channel_dropout: 0.1
    output_margin: 0.1
    input_clip: 4.0
collect:
  operator:
    variation:
      perturbation:
        rate_hz: 0.5
