# @package _global_
# The synthetic method with generator=variational, as one choice, so a sweep over methods can pair each
# generator with the synthetic method only (the baselines need no generator).
defaults:
  - override /generator: variational

method:
  name: synthetic
