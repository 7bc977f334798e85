# @package _global_
# Ablation of experiment=ablation: temperature = 0.8; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: temperature
  value: "0.8"
generator:
  temperature: 0.8
