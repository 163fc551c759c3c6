# A fixed (not trained): geometric over the state axes from -12.5, ratio 0.4.
name: fixed_12.5
learn: false
init: geometric
value: -12.5
