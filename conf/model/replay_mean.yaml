# Calibration baseline: blind replay by the clock of the time-normalised mean of the training
# demonstrations (each resampled onto the median length, averaged). See conf/model/replay.yaml.
defaults:
  - replay
  - _self_
mode: mean
