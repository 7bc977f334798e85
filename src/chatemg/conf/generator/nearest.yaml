# Trivial generator (issue 28; docs/method.md section 8): the real continuation of a training
# pool window whose prompt is closest (Euclidean over all prompt steps and channels), each
# completion drawn from the k nearest, unshifted; the energy score's nearest baseline. The
# library is the pool's windows of the job's length every `stride` samples. Its fitted state,
# the pool, is stored and registered like a trained model; it never reads past the prompt.
_target_: chatemg.generators.trivial.Nearest
k: 8
stride: 4
display:
  label: Nearest
  order: 100
  colour: maroon  # a trivial generator: one fixed colour, the bar to clear
