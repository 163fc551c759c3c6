# Truncated BPTT chunk of 20 steps (2 s at 100 ms); the Transformer sees the last 20 inputs.
name: w20
length: 20
