# @package _global_
# Ablation of experiment=ablation: flip = on (reversed channel order too); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: flip
  value: "on"
generator:
  train:
    flip: true
