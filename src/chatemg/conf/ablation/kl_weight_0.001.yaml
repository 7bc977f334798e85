# @package _global_
# Ablation of experiment=ablation: kl_weight = 0.001 (the variational generator); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
defaults:
  - override /generator: variational
ablation:
  knob: kl_weight
  value: "0.001"
generator:
  model:
    kl_weight: 0.001
