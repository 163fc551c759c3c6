# Offline behaviour cloning (truncated BPTT, MSE on normalised signals, AdamW).
epochs: 200            # passes over the fitting demos
batch_size: 6          # demos (episodes) per batch, padded to the longest, loss masked
lr: 1.0e-3             # AdamW learning rate (paper)
weight_decay: 0.01     # AdamW decoupled weight decay (torch's default)
grad_clip: 1.0         # max global gradient norm per step; null = off
horizon: 1             # predict the leader this many model steps ahead (1 = 100 ms)
val_fraction: 0.17     # share of the training demos held out for model selection (18 -> 3)
checkpoint_every: 10   # epochs between resumable checkpoints (train_state.pt, model.safetensors)
num_threads: 1         # torch CPU threads per run (these small models run fastest on 1; parallel runs do not fight); null = torch's default
device: cpu            # where training runs: cpu, cuda, or auto (cuda when torch sees one); the trained model executes on the CPU
seed: null             # seed of the weights' initialisation and the batch order (a training replicate); null = the root seed
members: 1             # a seed ensemble of this many encoders, executed as their mean (member i from training seed seed * members + i); 1 = one encoder
pick: mean              # with members > 1: execute the members' mean (mean), or the candidate with the most successes in
                        #   pick_trials closed-loop validation trials each (validation; ties: the lower validation loss)
pick_trials: 10         # validation trials per candidate with pick=validation (evaluate.split=validation seeds, never the test trials)
pick_every: null        # with pick=validation: each member's weights at every this many epochs are candidates too,
                        #   beside its best-validation weights (robomimic's rollout rate); null = those alone
pick_target: null       # with pick=validation: train the members one by one and stop at the first whose candidate has at
                        #   least this many of the pick_trials successes (at most `members`); null = train them all
# robust: the robustness measures, from the config group robust/ (conf/robust/*.yaml)
