# @package _global_
# The simulated operator's timing (collect.operator.variation, conf/collect/default.yaml).
# This preset: a steady operator, every trial at the plan's nominal timing: no per-trial or
# per-segment variation of the durations, no warp of the speed profile, no hesitations. Where the
# hand goes (path jitter and bow), the grip and the corrections at a felt contact vary as with
# operator=person; the scene's draws are the same.
collect:
  operator:
    variation:
      time_cv: 0.0
      segment_cv: 0.0
      profile_skew: 0.0
      pause_prob: 0.0
