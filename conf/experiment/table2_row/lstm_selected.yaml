# @package _global_
# Table II row: lstm, the configuration chosen on validation trials (docs/findings.md, "What was
# tried"): the paper's LSTM (hidden 50, dropout 0.25) with motion targets over 20-period chunks.
defaults:
  - /model: lstm
  - override /window: w20
  - override /objective: motion_chunk
