# Four-channel bilateral controller (per axis, every 2 ms): position sync theta_l - theta_f -> 0,
# action-reaction tau_l + tau_f -> 0, a disturbance observer (DOB) per joint and a reaction force
# observer (RFOB) whose estimate is the recorded torque. These are the only defaults of the law
# (ssm_imitation.control.bilateral.BilateralParams has none); a prototype found them stable at 2 ms.
kp: 400.0                  # position gain (1/s^2)
kd: 40.0                   # velocity gain (1/s)
kf: 1.0                    # force gain (-)
cutoff: 80.0               # common cut-off (rad/s) for the three filters below
cutoff_velocity: ${.cutoff}  # pseudo-differentiation cut-off (rad/s)
cutoff_dob: ${.cutoff}       # disturbance observer cut-off (rad/s)
cutoff_rfob: ${.cutoff}      # reaction force observer cut-off (rad/s)
nominal_inertia: scheduled # DOB/RFOB nominal inertia: "scheduled" = mass-matrix diagonal each step, "constant" = at reset (kg*m^2)
encoder_counts: 4096       # encoder counts per revolution (1.53 mrad per count); 0 = ideal angle
torque_quantisation: true  # measured motor torque in servo current steps (4.8 mN*m XM430, 6.5 mN*m XM540)
torque_noise_std: 0.0      # Gaussian noise on the measured motor torque (N*m); 0 = off
no_load_speed: 4.817       # servo no-load speed at 12 V (rad/s): the motoring torque limit falls linearly to 0 there; 0 = off
seed: 0                    # seed of the torque noise (the env factory may override it)
policy_reference: hold     # autonomous execution: leader response between policy updates, "hold" or "interpolate"
