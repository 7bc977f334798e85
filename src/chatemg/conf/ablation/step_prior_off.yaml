# @package _global_
# Ablation of experiment=ablation: step_prior = off (on: a learned logit per change from the
# current value, started at the training chunks' one-step-change histogram, the recipe's; off:
# the value head alone, the reference's); every other setting is the experiment's baseline.
# The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: step_prior
  value: "off"
generator:
  model:
    step_prior: false
