# @package _global_
# Ablation of experiment=ablation: flip = off; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: flip
  value: "off"
generator:
  train:
    flip: false
