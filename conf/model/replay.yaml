# Calibration baseline: blind replay by the clock of one training demonstration's leader angles and
# torques (the fitting demo of lowest index). Same contract as the encoders; no parameters, fitted
# from the demos by the trainer. The benchmark must fail it (docs/robot-and-tasks.md, "A benchmark that needs feedback").
_target_: ssm_imitation.models.Replay
obs_dim: 16        # model input values (read and ignored)
act_dim: 16        # model output values (leader pos rad, torque N*m)
mode: demo         # "demo": one training demonstration; "mean": the time-normalised mean (model=replay_mean)
max_len: ${task.max_steps}  # trajectory capacity (steps): the episode limit
