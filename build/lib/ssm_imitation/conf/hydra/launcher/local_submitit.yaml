# Runs as local submitit jobs (one process each, logs under the sweep dir): hydra/launcher=local_submitit
defaults:
  - submitit_local
  - _self_
timeout_min: 60    # wall-clock limit per run (min)
cpus_per_task: 1   # cores per run
mem_gb: 4          # memory per run (GB)
