# Closed-loop evaluation.
trials: 20
control_period: null   # model period at execution (s); null = the task's
lpf_tau: null          # first-order low-pass time constant on the policy output (s); null = off
# --- on-line (closed loop), owned by evaluate/online.py
batch: 1               # trials run side by side in one SerialEnv (each keeps its own state); 1 = one env
hf_cutoff_hz: 2.0      # smoothness: power share above this frequency (Hz) at the task's period; the demonstrated
                       # motions carry < 1 Hz, the Transformer's step-to-step vibration sits at 2-5 Hz (Nyquist
                       # 5 Hz at 100 ms); scaled by the speed-up at a faster evaluate.control_period (x4 at 25 ms)
video: false           # also write an MP4 of the first trial, one frame per control period (offscreen, MUJOCO_GL=egl)
video_camera: sideview # robosuite camera of the video (frontview, agentview, sideview, birdview)
