# Four-channel bilateral controller (per axis, every 2 ms).
kp: 400.0          # position gain (1/s^2)
kd: 40.0           # velocity gain (1/s)
kf: 1.0            # force gain
cutoff: 80.0       # pseudo-differentiation, DOB and RFOB cut-off (rad/s)
