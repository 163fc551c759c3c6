# Whole episodes: recurrent models see each episode at once, the Transformer the whole episode.
name: full         # label in run folder names
length: null       # null = whole episodes; the Transformer's context is then task.max_steps
