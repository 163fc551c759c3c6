# Closed-loop evaluation.
trials: 20
control_period: null   # model period at execution (s); null = the task's
lpf_tau: null          # first-order low-pass time constant on the policy output (s); null = off
