# What the encoder is trained to predict, and on which loop: see absolute.yaml for the keys.
# This preset: the paper's absolute targets over chunks of 20 periods (2 s), executed through
# temporal ensembling (ACT, Bi-ACT), teacher-forced.
name: chunk
target: absolute
chunk: 20
ensemble_decay: 0.05
rollout: 1
keyframe_weight: 0.0
