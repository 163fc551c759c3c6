# A learned, S4D-real initialisation A_n = -(n + 1).
name: s4d_real
learn: true
init: s4d_real
value: null
