# Mamba motion encoder (paper section III): linear 16 -> d_model, n_blocks Mamba blocks,
# 3 output linear layers, dropout 0.25 between them; selective SSM with a low-dimensional state.
_target_: ssm_imitation.models.Mamba
obs_dim: 16
act_dim: 16
d_model: 16
n_blocks: 1
d_state: 4
d_conv: 4
expand: 2
gmlp: false
dropout: 0.25
a_init: ${a_init}
