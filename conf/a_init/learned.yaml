# A learned, every diagonal element initialised at -1 (the paper).
name: learned
learn: true
init: constant     # constant | s4d_real (A_n = -(n + 1))
value: -1.0
