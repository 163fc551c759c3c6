# A fixed (not trained): geometric over the state axes from -0.1, ratio 0.4.
name: fixed_0.1
learn: false
init: geometric
value: -0.1
