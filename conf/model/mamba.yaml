# Mamba motion encoder (paper section III): linear 16 -> d_model, n_blocks Mamba blocks,
# 3 output linear layers; selective SSM with a low-dimensional state. The configuration the
# selection protocol chose (+experiment=select, docs/results/selection.md): the paper's
# (model=mamba_paper) without the output dropout, motion targets over 20-period chunks
# (objective=motion_chunk).
defaults:
  - override /objective@_global_.objective: motion_chunk  # chosen on validation trials
_target_: ssm_imitation.models.Mamba
obs_dim: 16        # model input values (follower pos rad, torque N*m)
act_dim: 16        # model output values (leader pos rad, torque N*m)
d_model: 16        # width after the input linear layer
n_blocks: 1        # residual Mamba blocks
d_state: 4         # SSM state dimension per inner channel (the paper's "SSM dimension")
d_conv: 4          # causal depthwise conv kernel (steps)
expand: 2          # d_inner = expand * d_model
gmlp: false        # Mamba's gated branch SiLU(z) * y inside the block
norm: false        # Mamba's RMSNorm before each block and before the head (bounds what the head sees)
dropout: 0.0       # between the output linear layers (the paper: 0.25, retention 0.75)
dt_rank: auto      # rank of the delta projection (auto = ceil(d_model / 16))
a_init: ${a_init}  # A initialisation and whether it is learned (conf/a_init)
scan: auto         # sequence-mode selective scan: numba (CPU), torch (chunked, any device), auto (numba on the CPU, torch on a GPU)
# +model.skips=false: a diagnostic without the blocks' residual and D skip (their linear paths from
# input to output; docs/findings.md); absent = true
chunk: ${objective.chunk}                    # periods predicted per step (conf/objective)
ensemble_decay: ${objective.ensemble_decay}  # temporal ensembling weight of the executed command
