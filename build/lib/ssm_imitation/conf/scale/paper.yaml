# @package _global_
# Paper scale (the defaults): 24 demos, 18 train / 6 test, 20 closed-loop trials.
