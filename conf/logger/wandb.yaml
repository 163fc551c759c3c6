# TorchRL's WandbLogger (`pip install wandb`, extra "wandb"); offline runs sync later with `wandb sync`.
_target_: torchrl.record.loggers.WandbLogger
save_dir: null       # folder of the local run files; null = <run>/logs
project: ssm_imitation
offline: false       # true: no network, files only
video_fps: 10
