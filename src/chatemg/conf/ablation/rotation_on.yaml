# @package _global_
# Ablation of experiment=ablation: rotation = on (all 8 channel rotations in training); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: rotation
  value: "on"
generator:
  train:
    rotations: 8
