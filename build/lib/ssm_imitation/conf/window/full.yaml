# Whole episodes: recurrent models see each episode at once, the Transformer the whole episode.
name: full
length: null
