# @package _global_
# The simulated operator's timing (collect.operator.variation, conf/collect/default.yaml).
# This preset: a person repeating a task, as collect/default.yaml sets it: each trial's movement
# time varies (time_cv), each segment's on top (segment_cv), the speed profile is warped
# (profile_skew), and a quarter of the segments start after a hesitation (pause_prob).
{}
