# Trivial generator (issue 28; docs/method.md section 8): the last prompt value plus real
# one-step changes of the intent's training pool (8-channel change rows drawn with replacement,
# one sequence per completion, clipped to 0..999), the energy score's random-walk baseline.
# Its fitted state, the pool, is stored and registered like a trained model.
_target_: chatemg.generators.trivial.RandomWalk
display:
  label: Random walk
  order: 90
  colour: goldenrod  # a trivial generator: one fixed colour, the bar to clear
