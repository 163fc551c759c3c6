# TorchRL's TensorboardLogger (`pip install tensorboard`, extra "tensorboard"):
# event files in <run>/logs/<exp_name>; view with `tensorboard --logdir outputs`.
_target_: torchrl.record.loggers.TensorboardLogger
log_dir: null        # folder; null = <run>/logs
