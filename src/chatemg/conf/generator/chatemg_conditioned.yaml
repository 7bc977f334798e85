# ChatEMG conditioned on the intent: generator=chatemg's recipe (the defaults below: the same
# network, prior, learning rate, budget and sampling) as ONE network for the three intents,
# an intent embedding added to both branches' inputs (model.n_intents), trained on every
# intent's chunks at once (three times the data per model; the same step budget). The
# benchmark fits, stores and counts it once per fold and gives each intent its view
# (chatemg.generators.conditioned).
defaults:
  - chatemg
  - _self_

_target_: chatemg.generators.conditioned.ConditionedChatEMGGenerator
model:
  n_intents: 3
display:
  label: ChatEMG (conditioned)
  order: 110
  primary: true  # a ChatEMG model: its comparisons make a table's primary family
  colour: C9
