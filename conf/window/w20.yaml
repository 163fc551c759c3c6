# Truncated BPTT chunk of 20 steps (2 s at 100 ms); the Transformer sees the last 20 inputs.
name: w20          # label in run folder names
length: 20         # chunk length of recurrent models and the Transformer's context (model steps)
