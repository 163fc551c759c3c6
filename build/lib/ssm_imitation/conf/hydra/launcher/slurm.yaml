# A sweep on a Slurm cluster: hydra/launcher=slurm hydra.launcher.partition=<name>
# A job that hits its time limit is requeued and resumes training from its run folder's
# train_state.pt (the run folder is the same after a requeue).
defaults:
  - submitit_slurm
  - _self_
timeout_min: 60          # wall-clock limit per job (min)
cpus_per_task: 2         # cores per job
mem_gb: 8                # memory per job (GB)
partition: null          # the cluster's partition (set on the command line)
array_parallelism: 64    # jobs of one sweep running at once
max_num_timeout: 3       # requeues after a time-out (training resumes)
