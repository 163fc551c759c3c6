"""Offline behaviour-cloning trainer and checkpoints (`train`, `load_policy`)."""

from ssm_imitation.train.checkpoint import CheckpointError, load_policy
from ssm_imitation.train.trainer import TrainResult, train, train_key

__all__ = ["CheckpointError", "TrainResult", "load_policy", "train", "train_key"]
