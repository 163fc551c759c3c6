# What the encoder is trained to predict, and on which loop: see absolute.yaml for the keys.
# This preset: motion_chunk, then the rows of the head's last layer that give the arm's joint
# angles refit by least squares on the fitting demonstrations in eval mode (refit_head,
# ssm_imitation/train/refit.py): the output dropout's shrinkage of the arm's motion undone, the
# gripper and the torques as trained.
name: motion_chunk_refit_arm
target: motion
chunk: 20
ensemble_decay: 0.05
rollout: 1
keyframe_weight: 0.0
refit_head: arm_angles
