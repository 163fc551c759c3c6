# Parallel runs on this machine (joblib, loky processes): hydra/launcher=local_parallel
defaults:
  - joblib
  - _self_
n_jobs: 2          # concurrent runs (one per core; each trains with train.num_threads threads)
