# Causal Transformer baseline (after Kobayashi et al. 2024); context = window (null = episode).
_target_: ssm_imitation.models.Transformer
obs_dim: 16
act_dim: 16
d_model: 32
n_heads: 4
n_layers: 2
dropout: 0.25
context: ${window.length}
max_len: ${task.max_steps}
