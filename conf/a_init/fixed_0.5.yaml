# A fixed (not trained): geometric over the state axes from -0.5, ratio 0.4.
name: fixed_0.5
learn: false
init: geometric
value: -0.5
