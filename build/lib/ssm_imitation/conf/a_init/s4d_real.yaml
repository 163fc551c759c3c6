# A learned, S4D-real initialisation A_n = -(n + 1).
name: s4d_real
learn: true        # A = -exp(A_log) is a parameter (stays negative)
init: s4d_real     # A_n = -(n + 1), n = 0 .. d_state - 1
value: null        # unused by s4d_real
