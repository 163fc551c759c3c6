# Closed-loop evaluation.
trials: 20
split: test            # trial seeds: "test" (the reported trials) or "validation" (disjoint seeds, for choosing a configuration)
first_trial: 0         # the split's trials first_trial .. first_trial + trials - 1 (a run that picks by validation trials
                       #   is judged on validation trials after the pick's: first_trial >= train.pick_trials)
control_period: null   # model period at execution (s); null = the task's
lpf_tau: null          # first-order low-pass time constant on the policy output (s); null = off
# --- on-line (closed loop), owned by evaluate/online.py
batch: 1               # trials run side by side in one SerialEnv (each keeps its own state); 1 = one env
hf_cutoff_hz: 2.0      # smoothness: arm-joint motion above this frequency (Hz, at the task's period), as a share of
                       # the variance and as an RMS amplitude (rad). Measured on teleoperated demos of all four
                       # tasks: 99 % of the leader's power lies below 0.4-0.8 Hz; above 2 Hz is < 0.02 % of the
                       # variance and < 1.5 mrad RMS (one encoder count), so motion above 2 Hz (up to the 5 Hz
                       # Nyquist of 100 ms) is step-to-step vibration, not task motion. Scaled by the speed-up at
                       # a faster evaluate.control_period (8 Hz at 25 ms, whose Nyquist is 20 Hz).
stability_every: 10    # loop gains (summary.json "stability"): probed at every this many steps of the first 2 test demos; null = none
video: false           # also write an MP4 of the first trial, one frame per control period (offscreen, MUJOCO_GL=egl)
video_camera: sideview # robosuite camera of the video (frontview, agentview, sideview, birdview)
# --- the control-PC link (evaluate/control_pc.py): the evaluation plays the control PC
link: inprocess        # inprocess: the policy runs in this process; udp: every control period the follower's observation
                       # goes to a served policy (ssm_imitation.policy.udp_link) and its reply is the reference
link_address: null     # with link=udp: "host:port" of a running `python -m ssm_imitation.serve`; null = the evaluation
                       # serves the policy itself, in a thread, on a free loopback port
link_key_file: null    # the link's key file (python -m ssm_imitation.serve --make-key FILE); null with link_address
                       # null = a fresh random key held in memory
link_deadline: 0.5     # share of the control period a reply may take; a later reply holds the last reference
link_max_misses: 3     # this many consecutive late replies stop the trial: hold position, failure kind link_lost
