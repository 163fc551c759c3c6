# Main config. `model` is chosen on the command line: python -m ssm_imitation +model=mamba
defaults:
  - task: case_loading
  - scene: varied
  - window: w20
  - a_init: learned
  - objective: absolute
  - bilateral: default
  - data: default
  - collect: default
  - operator: person
  - train: default
  - pick: none
  - evaluate: default
  - robust: none
  - logger: csv
  - _self_
  - scale: paper
  - override hydra/help: ssm_imitation

seed: 0
# Stages run in this order; each is skipped when its output exists for the same config.
stages: [collect, train, evaluate_offline, evaluate_online, report]
# The run's PNG figures (loss curve, offline prediction, state responses, closed-loop traces); the
# studies draw them only in the runs whose figures their report shows.
figures: true

hydra:
  run:
    dir: outputs/${task.name}/${hydra:runtime.choices.model}_${window.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra:runtime.choices.model}_${task.name}_${window.name}
  job:
    chdir: false
  output_subdir: null  # the app writes .hydra/ itself, once a run is accepted (a rejected run changes no record)
