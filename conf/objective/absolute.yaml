# What the encoder is trained to predict, and on which loop (ssm_imitation/train/objective.py), the
# same options for every encoder:
#   target           absolute: the leader's angles and torques `train.horizon` periods ahead (the paper's);
#                    motion: the leader relative to the follower now (leader - follower angles, leader +
#                    follower torques), normalised by that difference's statistics; the command adds it back;
#                    motion_angles: the angles so, the torques absolute
#   chunk            periods predicted at once (ACT's action chunk; 1 = the next one only), executed through
#                    temporal ensembling: each period's command is the weighted mean of every chunk's prediction
#   ensemble_decay   the ensembling weight exp(-m i) of the i-th oldest prediction (0 = the plain mean; m > 0
#                    trusts the oldest predictions more, m < 0 the newest)
#   rollout          periods of its own commands the loss sees through the closed loop (1 = teacher forcing)
#   keyframe_weight  extra loss weight of the steps where the leader's motion changes (0 = off)
#   refit_head       after training, the head's last layer refit by least squares: all outputs, arm_angles
#                    (the arm's angles only, the gripper and the torques as trained) or none (absent = none)
# This preset: the paper's literal objective.
name: absolute
target: absolute
chunk: 1
ensemble_decay: 0.0
rollout: 1
keyframe_weight: 0.0
