# `python -m ssm_imitation.collect --help` (and `ssm-imitation-collect --help`).
app_name: ssm_imitation.collect
header: |-
  ssm_imitation.collect: collect (or resume, or find cached) the demonstration set of a task by
  bilateral teleoperation with the simulated operator; prints its folder (data.root/<task>-<hash>).
footer: |-
  Hydra's own flags: --hydra-help. Print the composed config: --cfg job (add --resolve to resolve it).
template: |-
  ${hydra.help.header}

  Usage: python -m ssm_imitation.collect [GROUP=OPTION ...] [KEY=VALUE ...]   (console script: ssm-imitation-collect)

  == Config groups (GROUP=OPTION) ==
  $APP_CONFIG_GROUPS

  == Main options ==
  task=case_loading                   the task: case_loading, cup_placing, up_down_repetitive, up_down_twice
  seed=0                              root seed of the demonstrations (each derives its own)
  collect.n_demos=24 collect.n_train=18   demonstrations kept, and how many train
  collect.max_attempts=5              attempts per demonstration before the collection fails
  collect.pictures=true               signals.png and stills.png in the set's folder
  data.root=PATH                      demonstration cache (env SSM_IMITATION_DATA; default ~/.cache/ssm_imitation/demos)
  scale=quick                         5 demos (3 train, 2 test)

  Export: python -m ssm_imitation.data.robomimic FOLDER OUT.hdf5 ; python -m ssm_imitation.data.lerobot FOLDER OUT_DIR

  ${hydra.help.footer}
