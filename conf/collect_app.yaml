# Primary config of the collection app (python -m ssm_imitation.collect): the main config with a
# run folder that names no model (the collection log goes there; the set goes to data.root).
defaults:
  - config
  - _self_
  - override hydra/help: collect

hydra:
  run:
    dir: outputs/collect/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/collect/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${task.name}
