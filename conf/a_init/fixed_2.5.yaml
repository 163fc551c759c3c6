# A fixed (not trained): geometric over the state axes from -2.5, ratio 0.4.
name: fixed_2.5
learn: false
init: geometric
value: -2.5
