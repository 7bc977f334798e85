# The built-in simulator (chatemg.data.simulated): no download; every result says "simulated".
name: simulated
root: null
options:
  seed: 0
  n_subjects: 5
  recordings_per_condition: 3
