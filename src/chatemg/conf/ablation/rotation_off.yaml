# @package _global_
# Ablation of experiment=ablation: rotation = off (the recorded channel order only); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: rotation
  value: "off"
generator:
  train:
    rotations: 1
