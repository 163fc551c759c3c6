# Offline behaviour cloning (truncated BPTT, MSE on normalised signals, AdamW).
epochs: 200
batch_size: 6
lr: 1.0e-3
horizon: 1      # predict the leader this many model steps ahead
