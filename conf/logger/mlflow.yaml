# TorchRL's MLFlowLogger (`pip install mlflow-skinny`, extra "mlflow").
_target_: torchrl.record.loggers.MLFlowLogger
tracking_uri: null   # e.g. http://localhost:5000; null = a file store in <run>/logs/mlruns (MLFLOW_ALLOW_FILE_STORE set)
video_fps: 10
