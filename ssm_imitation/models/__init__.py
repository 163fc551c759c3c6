"""Motion encoders as TensorDict modules: `Mamba`, `LSTM`, `Transformer` (see `base.Encoder`), and the
blind `Replay` calibration baselines with the same contract; `SeedEnsemble`, encoders of one config
executed as their mean (`train.members`)."""

from ssm_imitation.models.base import Encoder
from ssm_imitation.models.ensemble import SeedEnsemble
from ssm_imitation.models.lstm import LSTM
from ssm_imitation.models.mamba import Mamba
from ssm_imitation.models.replay import Replay
from ssm_imitation.models.transformer import Transformer

__all__ = ["Encoder", "LSTM", "Mamba", "Replay", "SeedEnsemble", "Transformer"]
