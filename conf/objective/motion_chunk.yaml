# What the encoder is trained to predict, and on which loop: see absolute.yaml for the keys.
# This preset: motion targets over chunks of 20 periods (2 s), executed through temporal ensembling
# (ACT's rule, the oldest predictions weighted a little more), teacher-forced.
name: motion_chunk
target: motion
chunk: 20
ensemble_decay: 0.05
rollout: 1
keyframe_weight: 0.0
