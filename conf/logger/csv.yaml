# Run metrics through TorchRL's CSVLogger (default): <run>/logs/<exp_name>/scalars/<name>.csv,
# videos as tensors under videos/ (MP4 there needs torchcodec; the run's own MP4 is online/trial.mp4).
_target_: torchrl.record.loggers.CSVLogger
log_dir: null        # folder; null = <run>/logs
video_format: pt     # pt (torch.save), memmap or mp4 (torchcodec)
video_fps: 10        # frames per second of a logged video (one frame per 100 ms control period)
