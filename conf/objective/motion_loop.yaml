# What the encoder is trained to predict, and on which loop: see absolute.yaml for the keys.
# This preset: motion_chunk trained through the closed loop: the loss also sees a second pass whose
# follower angles are the first pass's commands (objective.rollout=2).
name: motion_loop
target: motion
chunk: 20
ensemble_decay: 0.05
rollout: 2
keyframe_weight: 0.0
