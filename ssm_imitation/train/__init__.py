"""Offline behaviour-cloning trainer (`train`) and its resumable state; checkpoints are
`ssm_imitation.policy.checkpoint`'s."""

from ssm_imitation.train.trainer import TrainResult, train, train_key

__all__ = ["TrainResult", "train", "train_key"]
