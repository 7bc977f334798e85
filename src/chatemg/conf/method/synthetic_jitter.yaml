# @package _global_
# The synthetic method with generator=jitter, as one choice, so a sweep over methods can pair each
# generator with the synthetic method only (the baselines need no generator).
defaults:
  - override /generator: jitter

method:
  name: synthetic
