# A learned, every diagonal element initialised at -1 (the paper).
name: learned
learn: true        # A = -exp(A_log) is a parameter (stays negative)
init: constant     # constant | s4d_real (A_n = -(n + 1)) | geometric
value: -1.0        # initial value of every entry (1/s in units of delta)
