# LSTM baseline (after Sasagawa et al. 2020), same input/output contract; TorchRL's LSTMModule.
_target_: ssm_imitation.models.LSTM
obs_dim: 16        # model input values (follower pos rad, torque N*m)
act_dim: 16        # model output values (leader pos rad, torque N*m)
hidden: 50         # LSTM units per layer
num_layers: 2      # stacked LSTM layers
dropout: 0.25      # between LSTM layers
chunk: ${objective.chunk}                    # periods predicted per step (conf/objective)
ensemble_decay: ${objective.ensemble_decay}  # temporal ensembling weight of the executed command
