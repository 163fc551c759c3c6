# What the encoder is trained to predict, and on which loop: see absolute.yaml for the keys.
# This preset: motion_chunk, then the head's last layer refit by least squares on the fitting
# demonstrations in eval mode (refit_head, ssm_imitation/train/refit.py): the output dropout's
# shrinkage of the fitted motion undone.
name: motion_chunk_refit
target: motion
chunk: 20
ensemble_decay: 0.05
rollout: 1
keyframe_weight: 0.0
refit_head: all
