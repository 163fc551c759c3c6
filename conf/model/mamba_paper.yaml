# Mamba motion encoder, the paper's configuration (section III): linear 16 -> d_model, n_blocks Mamba blocks,
# 3 output linear layers, dropout 0.25 between them; selective SSM with a low-dimensional state.
# Its training target and the choice of its weights are the selection's (the mamba_paper blocks of
# +experiment=select, docs/findings.md): motion targets over 20-period chunks with the arm's rows of
# the head refit, and the pick by validation trials (conf/pick/validation.yaml: up to ten encoders,
# the one executed chosen on validation trials). objective=absolute pick=none is the paper's literal
# target and training (Table II's mamba_w20_absolute); pick=none trains one encoder.
defaults:
  - override /objective@_global_.objective: motion_chunk_refit_arm
  - override /pick@_global_.pick: validation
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
dropout: 0.25      # between the output linear layers (retention 0.75)
dt_rank: auto      # rank of the delta projection (auto = ceil(d_model / 16))
a_init: ${a_init}  # A initialisation and whether it is learned (conf/a_init)
scan: auto         # sequence-mode selective scan: numba (CPU), torch (chunked, any device), auto (numba on the CPU, torch on a GPU)
chunk: ${objective.chunk}                    # periods predicted per step (conf/objective)
ensemble_decay: ${objective.ensemble_decay}  # temporal ensembling weight of the executed command
