# LSTM baseline (after Sasagawa et al. 2020), same input/output contract.
_target_: ssm_imitation.models.LSTM
obs_dim: 16
act_dim: 16
hidden: 50
num_layers: 2
dropout: 0.25
