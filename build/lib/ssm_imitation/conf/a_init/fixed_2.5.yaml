# A fixed (not trained, a buffer): geometric over the state axes from -2.5, ratio 0.4.
name: fixed_2.5
learn: false       # A is a buffer, not a parameter
init: geometric    # A_n = value * ratio**n, n = 0 .. d_state - 1
value: -2.5         # most negative entry (1/s in units of delta)
ratio: 0.4         # factor between successive entries
