# Causal Transformer baseline (after Kobayashi et al. 2024); context = window (null = episode).
_target_: ssm_imitation.models.Transformer
obs_dim: 16        # model input values (follower pos rad, torque N*m)
act_dim: 16        # model output values (leader pos rad, torque N*m)
d_model: 32        # token width
n_heads: 4         # attention heads
n_layers: 2        # pre-LN encoder layers
d_ff: 128          # feed-forward width
dropout: 0.25      # attention and residual dropout
context: ${window.length}   # attention window (steps); null = the whole episode (up to max_len)
max_len: ${task.max_steps}  # episode limit (control periods): with context null the capacity is max_len + 1 observations
chunk: ${objective.chunk}                    # periods predicted per step (conf/objective)
ensemble_decay: ${objective.ensemble_decay}  # temporal ensembling weight of the executed command
